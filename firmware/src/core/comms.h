/*
 * The robot's messages: the link layer (swarmfw/link.h) between the missions and the radio,
 * and the clock the base station's beacons discipline (swarmfw/timesync.h).
 *
 * Each step hands the packets the radio delivered to the link, reports the outcome of the
 * packet in flight, runs the link's timers, takes the complete messages out of the inbox (time
 * beacons feed the clock; everything else goes to the mission), and, when the radio is idle,
 * sends the link's next packet, listening before it talks if so configured.
 */
#ifndef SWARMFW_CORE_COMMS_H
#define SWARMFW_CORE_COMMS_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/fw.h"
#include "swarmfw/link.h"
#include "swarmfw/msg.h"
#include "swarmfw/timesync.h"

/* The base station's node id: robots send position requests there. */
#define FW_BASE_STATION_ID 0xFEu

/* Listen before talk: the channel counts as busy this long after a packet was heard. RPD is a
 * snapshot of the last 40 us; another node's band record is a burst of frames 300 us apart
 * (the RPD settling and the TX settling between two of its fragments), and a look into one of
 * those gaps would start a packet that collides with the burst's next frame. */
#define FW_LBT_HOLD_US 1000u
/* ... and before each look the radio listens a random 0..FW_LBT_LISTEN_US first: two robots
 * whose bursts run in step (one's frame 0..300 us after the other's: each looks while the
 * other is still settling, RPD blind 170 us after a send, the transmitter 130 us before its
 * frame) would otherwise pass each other's looks frame after frame. */
#define FW_LBT_LISTEN_US 300u

struct fw_robot;

struct fw_comms {
	struct link link;
	struct timesync clock;
	bool in_flight;      /* a packet of the link is on the radio */
	bool listen_first;   /* listen before talk (radio.listen_before_talk) */
	bool radio_lost;     /* the radio failed and the outbox was aborted (link_abort_all) */
	uint64_t heard_us;   /* when the radio last delivered a packet (HAL_WAKE_NEVER: never) */
	uint64_t look_us;    /* LBT: the next look, after its random listen (HAL_WAKE_NEVER: none) */
	uint32_t prng;       /* xorshift32 state of the listens, seeded with the link */
	uint32_t beacons;    /* time beacons taken */
	uint32_t busy_looks; /* sends put off because the channel was busy */
};

/* Prepares the link and the clock from the configuration; no hardware. */
int32_t fw_comms_init(struct fw_comms *c, const struct fw_config *cfg);

/* Seeds the link's random backoff from the robot's entropy (at its first step). */
int32_t fw_comms_seed(struct fw_comms *c, uint8_t self_id, uint32_t seed);

/* One step's share of the messages (see above); lowers *wake_us. */
int32_t fw_comms_service(struct fw_robot *robot, uint64_t now_us, uint64_t *wake_us);

/*
 * Packs `m` into `buf` (of `cap` bytes) and queues it for `dest` (a robot, FW_BASE_STATION_ID
 * or LINK_DEST_BROADCAST). A message of more than LINK_COPY_MAX_BYTES is sent from `buf`,
 * which must stay unchanged until link_message_state() says DONE or FAILED; shorter ones are
 * copied. *id (may be NULL) gets the message id. Returns link_send()'s status.
 */
int32_t fw_comms_send(struct fw_robot *robot, uint8_t dest, const struct msg *m, uint8_t *buf,
		      uint16_t cap, uint8_t *id);

/* Local time -> swarm time and back; FW_ERR_STATE before the first beacon. */
int32_t fw_comms_swarm_us(const struct fw_comms *c, uint64_t local_us, uint64_t *swarm_us);
int32_t fw_comms_local_us(const struct fw_comms *c, uint64_t swarm_us, uint64_t *local_us);

#endif /* SWARMFW_CORE_COMMS_H */
