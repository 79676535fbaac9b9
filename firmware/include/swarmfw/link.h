/*
 * The link layer: an outbox and an inbox of messages over 32-byte radio packets, with repair
 * of broadcast losses and listen-before-talk. It never touches the radio: the robot's glue
 * hands it every received packet (link_receive), asks it for the next packet to send
 * (link_next_packet), sends that packet with the nRF24L01 driver (unicast with auto-ack, or
 * broadcast without) and reports the outcome (link_tx_done). One packet is in flight at a
 * time. Pure C, no HAL, no allocation; all state is in struct link.
 *
 * Messages are packed messages of swarmfw/msg.h (version and type are checked on both sides)
 * cut into fragments of swarmfw/frag.h. Outbox: LINK_OUTBOX_ENTRIES messages; one of at most
 * LINK_COPY_MAX_BYTES (every one-fragment message) is copied, a longer one is sent from the
 * caller's buffer, which must stay unchanged while link_message_state() says QUEUED, SENDING
 * or REPAIR_WAIT. Inbox: the reassembler's slots; a complete message stays in its slot until
 * the next link_inbox_take() or link_inbox_release().
 *
 * Unicast (dest = a node id): every fragment asks for the radio's auto-ack; a fragment whose
 * ack never came (link_tx_done with FW_ERR_TIMEOUT) is sent again after a random backoff, up
 * to unicast_retries times, then the message FAILED.
 *
 * Broadcast (dest = LINK_DEST_BROADCAST) is not acked; cfg.repair chooses the repair:
 * - LINK_REPAIR_NONE: every fragment once.
 * - LINK_REPAIR_REPEAT: every fragment repeat_count times (in rounds: all fragments, then all
 *   again, so a burst does not take every copy of one fragment).
 * - LINK_REPAIR_NACK: every fragment once, marked FRAG_FLAG_REPAIR. A receiver that holds
 *   part of such a message sends a NACK (MSG_TYPE_NACK, unicast to the sender, acked) with
 *   its missing set nack_delay_us + its slot of the jitter window after the last fragment it
 *   got (slot self_id % LINK_NACK_SLOTS of nack_jitter_us / LINK_NACK_SLOTS, at a random
 *   point in it: receivers that all got the last fragment at one instant do not NACK
 *   together; each new fragment re-arms the timer), again every nack_retry_us without
 *   progress (after a NACK that got no ack: NACK_FAIL_RETRY_US plus a slot), at most
 *   nacks_max times. The sender waits nack_window_us after each round (or the first
 *   NACK + nack_jitter_us + LINK_NACK_GATHER_US, whichever is sooner) and rebroadcasts the
 *   union of the missing sets: at most nack_rounds_max repair rounds. A NACK that comes
 *   while a round is still going out adds its fragments to the next round (not to this one,
 *   which would send them again and again): each round sends each fragment at most once, so
 *   a message costs at most (nack_rounds_max + 1) * count packets, whatever the NACKs. A receiver that got no
 *   fragment at all cannot NACK: at the losses this is built for (<= 0.5) that happens with
 *   probability 0.5^count. A one-fragment broadcast (a sample, a beacon) gives a receiver
 *   nothing to NACK from: under LINK_REPAIR_NACK it is sent repeat_count times instead.
 * Erasure coding is not implemented: see docs/protocol.md for the measurement behind that.
 *
 * One large message at a time. A receiver has FRAG_LARGE_SLOTS (1) slot for messages of more
 * than FRAG_SMALL_FRAGMENTS_MAX fragments and refuses the fragments of a second one, which
 * it then cannot NACK. So a node sends its large messages one after the other (a second one
 * waits until the first is DONE), and it does not start one while it hears another node's
 * large message (the floor: floor_us after the last such fragment plus a random 0..floor_us
 * drawn once per floor, so that two waiting nodes do not start together; and a large message queued starts only
 * after a random 0..start_spread_us, so that nodes queueing at the same instant do not start
 * together before either has heard the other). This serializes band records swarm-wide
 * among nodes that hear each other; hidden nodes still overlap, and then the losers time out.
 *
 * Listen before talk: link_next_packet() takes `channel_busy` (the radio's RPD, sampled just
 * before); when it is set the link backs off backoff_slot_us * (1 + a random 0..2^e - 1), e
 * growing by one per busy look up to backoff_exp_max and reset by a packet sent. The random
 * numbers come from the link's own xorshift32 PRNG, seeded by link_init().
 *
 * Timers: link_poll() (and link_next_packet(), which runs the same timers) abandons stale
 * reassemblies, ends repair waits, and arms NACKs; *wake_us says when something next falls
 * due (HAL_WAKE_NEVER: only a packet or a send can change anything).
 *
 * RAM: sizeof(struct link) is about 3.9 KB with the defaults (the reassembler 3.3 KB, the
 * outbox 6 x 72 B, timers and state); tests/kernels/test_link.py prints and bounds it.
 */
#ifndef SWARMFW_LINK_H
#define SWARMFW_LINK_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/frag.h"

#define LINK_DEST_BROADCAST 255     /* dest of a broadcast; not a node id */
#define LINK_OUTBOX_ENTRIES 6
#define LINK_COPY_MAX_BYTES 24      /* messages up to this size are copied (MSG_SINGLE_MAX_BYTES) */
#define LINK_NACK_GATHER_US 4000    /* slack after the first NACK's jitter window */
#define LINK_NACK_SLOTS 8           /* the NACK jitter window in slots, by node id % 8 */
#define LINK_PACKET_MAX_BYTES 32

enum link_repair {
	LINK_REPAIR_NONE = 0,
	LINK_REPAIR_REPEAT = 1,
	LINK_REPAIR_NACK = 2,
};

/* States of an outbox message (link_message_state). */
enum link_msg_state {
	LINK_MSG_FREE = 0,        /* not in the outbox */
	LINK_MSG_QUEUED = 1,      /* waiting; nothing sent yet */
	LINK_MSG_SENDING = 2,     /* fragments going out (first round, a repeat or a repair) */
	LINK_MSG_REPAIR_WAIT = 3, /* NACK: waiting for NACKs after a round */
	LINK_MSG_DONE = 4,        /* finished (unicast: every fragment acked); buffer free */
	LINK_MSG_FAILED = 5,      /* a fragment got no ack (unicast) or could not be sent after the
				   * retries, or the message was aborted; buffer free */
};

/* link_config_default() gives the values in parentheses. */
struct link_config {
	uint8_t repair;            /* enum link_repair (LINK_REPAIR_NACK) */
	uint8_t repeat_count;      /* REPEAT (and one-fragment broadcasts under NACK):
				    * transmissions of each fragment, 1..8 (2) */
	uint8_t nack_rounds_max;   /* NACK: repair rounds a message may get, 0..64 (32) */
	uint8_t nacks_max;         /* NACK: NACKs per message without progress, 1..32 (8) */
	uint8_t unicast_retries;   /* resends of an unacked unicast packet, 0..15 (3) */
	uint8_t backoff_exp_max;   /* LBT: largest backoff exponent, 0..10 (5) */
	uint16_t backoff_slot_us;  /* LBT: backoff slot, 1..10000 (250) */
	uint32_t reassembly_timeout_us; /* abandon a message this long without a fragment,
					 * 1000..60000000 (1000000) */
	uint32_t dup_window_us;    /* remember completed messages this long, 1000..600000000
				    * (10000000) */
	uint32_t nack_delay_us;    /* receiver: NACK this long after the last fragment, 100..
				    * 1000000 (3000) */
	uint32_t nack_jitter_us;   /* ... plus a random 0..this, 0..1000000 (6000) */
	uint32_t nack_retry_us;    /* ... again after this long without progress, 1000..10000000
				    * (40000) */
	uint32_t nack_window_us;   /* sender: wait this long after a round for NACKs, 1000..
				    * 10000000 (60000) */
	uint32_t floor_us;         /* hold a large message while another node's large message
				    * was heard within this long (+ a random 0..floor_us), 0..
				    * 10000000 (100000; 0: no floor) */
	uint32_t start_spread_us;  /* a large message queued starts after a random 0..this,
				    * 0..10000000 (100000) */
};

/* One packet to send: nrf24l01_send_unicast(dest) when `ack`, else nrf24l01_send_broadcast. */
struct link_packet {
	uint8_t dest;  /* node id, or LINK_DEST_BROADCAST */
	uint8_t ack;   /* 1: unicast with auto-ack */
	uint8_t len;   /* 1..32 */
	uint8_t data[LINK_PACKET_MAX_BYTES];
};

/* A complete message from the inbox. `data` stays valid until the next link_inbox_take() or
 * link_inbox_release() (or link_init()). */
struct link_message {
	uint8_t sender_id;
	uint8_t type;        /* enum msg_type (= data[1]) */
	uint8_t message_id;
	uint8_t slot;        /* internal: the reassembly slot holding it */
	uint16_t len;        /* bytes of data, header included: msg_parse(data, len, ...) */
	uint64_t rx_us;      /* now_us of the link_receive() that completed it */
	const uint8_t *data;
};

struct link_stats {
	uint32_t packets_sent;       /* packets handed out by link_next_packet() */
	uint32_t copies_sent;        /* of those, fragments sent again (repeat, repair, retry) */
	uint32_t nacks_sent;
	uint32_t nacks_received;     /* NACKs for this node's messages */
	uint32_t nacks_late;         /* ... for a message no longer in the outbox or out of rounds */
	uint32_t backoffs;           /* busy channel looks */
	uint32_t floor_holds;        /* looks at a large message held by the floor */
	uint32_t unicast_failures;   /* link_tx_done with a failure (a broadcast's too) */
	uint32_t messages_queued;
	uint32_t messages_done;
	uint32_t messages_failed;
	uint32_t packets_received;
	uint32_t packets_foreign;    /* refused before reassembly: own sender id, unknown type */
	uint32_t messages_received;  /* complete messages put in the inbox */
	uint32_t messages_refused;   /* complete but with a wrong version or type byte */
	struct frag_stats frag;
};

/* Internal: one outbox message. */
struct link_out {
	uint8_t state;       /* enum link_msg_state */
	uint8_t dest;
	uint8_t round;       /* REPEAT: rounds sent; NACK: repair rounds started */
	uint8_t attempts;    /* unicast: failed sends of the current fragment */
	uint8_t todo[FRAG_MASK_BYTES]; /* fragments still to send in this round */
	uint32_t order;      /* queue order */
	uint64_t wait_until_us; /* REPAIR_WAIT: end of the wait; SENDING: not before (retry) */
	struct frag_tx tx;
	/* A copied message has one fragment and is never NACK-repaired; a NACK-repaired one has
	 * more than one and is never copied: the two share the bytes. */
	union {
		uint8_t copy[LINK_COPY_MAX_BYTES];
		uint8_t next[FRAG_MASK_BYTES]; /* NACK: fragments NACKed while SENDING, for the
						* next round */
	} u;
};

/* Internal: a receiver's NACK timer for one reassembly slot. */
struct link_nack_timer {
	uint64_t at_us;      /* when to NACK (HAL_WAKE_NEVER: not armed) */
	uint8_t sent;        /* NACKs sent since the last progress */
};

struct link {
	uint32_t magic;
	struct link_config cfg;
	uint8_t self_id;
	uint8_t next_message_id;
	uint8_t backoff_exp;
	uint8_t inflight_kind;  /* internal: 0 none, 1 outbox fragment, 2 NACK */
	uint8_t inflight_index; /* outbox entry or reassembly slot */
	uint8_t inflight_fragment;
	uint8_t taken_slot;     /* inbox: the slot handed out last, or FRAG_SLOT_NONE */
	uint32_t prng;
	uint32_t next_order;
	uint64_t backoff_until_us;
	uint64_t floor_until_us; /* another node's large message was heard: hold ours until then */
	uint32_t floor_jitter_us; /* the random part of the current floor, drawn once per floor */
	uint32_t reserved;
	struct link_stats stats;
	struct link_out out[LINK_OUTBOX_ENTRIES];
	struct link_nack_timer nack[FRAG_SLOTS];
	struct frag_reassembler rx;
};

void link_config_default(struct link_config *cfg);

/* Checks every field against the ranges above. FW_OK, FW_ERR_CONFIG (*bad_field, if not NULL,
 * names the field), FW_ERR_INVALID_ARG for NULL. */
int32_t link_config_check(const struct link_config *cfg, const char **bad_field);

/* `self_id`: this node's id (its radio's node address byte), not LINK_DEST_BROADCAST. `seed`
 * seeds the PRNG (the robot's entropy; 0 is allowed) and the first message id. Returns FW_OK,
 * FW_ERR_INVALID_ARG, FW_ERR_CONFIG. */
int32_t link_init(struct link *l, const struct link_config *cfg, uint8_t self_id, uint32_t seed);

/*
 * Queues a packed message (msg_pack) for `dest`. *message_id (may be NULL) gets its id, the
 * handle for link_message_state(). Returns FW_OK; FW_ERR_INVALID_ARG (NULL, a message that
 * is not a valid msg.h header, dest == self_id, length 0 or above FRAG_MESSAGE_MAX_BYTES);
 * FW_ERR_NOT_SUPPORTED (a type msg.h does not define); FW_ERR_NO_MEMORY (outbox full: every
 * entry QUEUED, SENDING or REPAIR_WAIT); FW_ERR_STATE (not initialised).
 */
int32_t link_send(struct link *l, uint8_t dest, const uint8_t *msg, uint16_t len, uint64_t now_us,
		  uint8_t *message_id);

/* The state of the outbox message with this id (enum link_msg_state). FW_ERR_NOT_FOUND when
 * no entry has it (never queued, or its entry was reused). */
int32_t link_message_state(const struct link *l, uint8_t message_id, uint32_t *state);

/* Takes the next message id without queueing anything (for a packet built at the instant it
 * is sent, e.g. the base station's time beacon carrying its own start time). */
int32_t link_message_id_reserve(struct link *l, uint8_t *message_id);

/*
 * Whether link_next_packet() would hand out a packet now, without taking it: FW_OK when one
 * is due (sample the channel, then ask for it); FW_ERR_NOT_FOUND or FW_ERR_BUSY (a backoff)
 * with *wake_us as link_next_packet() gives them; FW_ERR_STATE while a packet is in flight.
 * Runs the timers, as link_poll() does.
 */
int32_t link_packet_due(struct link *l, uint64_t now_us, uint64_t *wake_us);

/*
 * The next packet to send now. Returns FW_OK with *out filled (then exactly one
 * link_tx_done() must follow before the next packet); FW_ERR_BUSY when the channel is busy
 * or a backoff runs: try again at *wake_us; FW_ERR_NOT_FOUND when nothing is due (*wake_us:
 * when something may be, or HAL_WAKE_NEVER); FW_ERR_STATE while a packet is in flight.
 */
int32_t link_next_packet(struct link *l, uint64_t now_us, bool channel_busy,
			 struct link_packet *out, uint64_t *wake_us);

/* The outcome of the packet in flight: FW_OK (sent; acked if it asked for an ack), or any
 * failure status (FW_ERR_TIMEOUT: no ack; any other: the radio could not send it). A failed
 * packet, unicast or broadcast, is not counted as sent: it goes again after a random backoff,
 * up to unicast_retries times, then its message FAILED. FW_ERR_STATE if no packet is in
 * flight; FW_OK (nothing changes) when its message was aborted meanwhile. */
int32_t link_tx_done(struct link *l, int32_t status, uint64_t now_us);

/* Ends the outbox message with this id, if QUEUED, SENDING or REPAIR_WAIT, as FAILED: its
 * buffer is the caller's again (a packet in flight was already copied out by the radio;
 * its link_tx_done() still follows). FW_OK, FW_ERR_NOT_FOUND (no active message has it),
 * FW_ERR_INVALID_ARG. */
int32_t link_abort(struct link *l, uint8_t message_id);

/* The radio is gone: every active outbox message FAILED, every NACK timer disarmed (nothing
 * can go out). *aborted (may be NULL) gets how many messages ended. FW_OK, FW_ERR_INVALID_ARG. */
int32_t link_abort_all(struct link *l, uint32_t *aborted);

/*
 * One received packet (1..32 bytes, any pipe). For time-critical messages pass the time the
 * packet arrived (the radio IRQ's time), not the time it was drained: it becomes rx_us.
 * Returns FW_OK (stored, completing, or a duplicate), FW_ERR_INVALID_ARG (malformed or
 * refused), FW_ERR_NOT_SUPPORTED (a type msg.h does not define), FW_ERR_NO_MEMORY (no slot).
 * No packet can corrupt state: refused packets change only the counters.
 */
int32_t link_receive(struct link *l, const uint8_t *pkt, uint8_t len, uint64_t now_us);

/* The oldest complete message (releasing the one taken before). FW_ERR_NOT_FOUND if none. */
int32_t link_inbox_take(struct link *l, struct link_message *out);

/* Releases the message taken last (its data pointer becomes invalid). FW_OK also when none. */
int32_t link_inbox_release(struct link *l);

/* Runs the timers (see above) and says when they next fall due. */
int32_t link_poll(struct link *l, uint64_t now_us, uint64_t *wake_us);

int32_t link_stats_get(const struct link *l, struct link_stats *stats);

#endif /* SWARMFW_LINK_H */
