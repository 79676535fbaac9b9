/* The robot's messages (see core/comms.h). */
#include "core/comms.h"

#include <stddef.h>

#include "core/robot.h"
#include "swarmfw/frag.h"
#include "swarmfw/status.h"

int32_t fw_comms_init(struct fw_comms *c, const struct fw_config *cfg)
{
	struct link_config link_cfg;
	struct timesync_config clock_cfg;

	if (c == NULL || cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*c = (struct fw_comms){.listen_first = cfg->radio.listen_before_talk != 0u, .heard_us = FW_WAKE_NEVER,
			       .look_us = FW_WAKE_NEVER, .prng = 0x9E3779B9u ^ cfg->robot_id};
	link_config_default(&link_cfg);
	link_cfg.repair = (uint8_t)cfg->radio.repair;
	link_cfg.repeat_count = (uint8_t)cfg->radio.repeat_count;
	timesync_config_default(&clock_cfg);
	int32_t rc = link_init(&c->link, &link_cfg, (uint8_t)cfg->robot_id, cfg->robot_id);
	if (rc == FW_OK) {
		rc = timesync_init(&c->clock, &clock_cfg);
	}
	return rc;
}

int32_t fw_comms_seed(struct fw_comms *c, uint8_t self_id, uint32_t seed)
{
	struct link_config cfg = c->link.cfg;

	c->prng = (seed ^ 0x5BD1E995u) != 0u ? seed ^ 0x5BD1E995u : 0x9E3779B9u;

	return link_init(&c->link, &cfg, self_id, seed);
}

/*
 * A beacon carries the base station's swarm time at the start of its frame; the robot took it
 * at the interrupt that ended the frame. The frame's air time (one fragment: the fragment
 * header, the message and the message's CRC) is what lies between the two.
 */
static void beacon_take(struct fw_robot *robot, const struct link_message *m,
			const struct msg *beacon)
{
	struct fw_comms *c = &robot->comms;
	uint32_t air_us = 0u;

	if (nrf24l01_air_time_us(&robot->dev.radio_cfg, (uint8_t)(FRAG_HEADER_BYTES + m->len + FRAG_CRC_BYTES),
				 &air_us) != FW_OK || m->rx_us < air_us) {
		return;
	}
	if (timesync_beacon(&c->clock, m->rx_us - air_us, beacon->u.time_beacon.swarm_us) == FW_OK) {
		c->beacons++;
	}
}

static void inbox_drain(struct fw_robot *robot, uint64_t now_us)
{
	struct link_message m;
	struct msg parsed;

	while (link_inbox_take(&robot->comms.link, &m) == FW_OK) {
		if (msg_parse(m.data, m.len, &parsed) != FW_OK) {
			continue; /* the link checked version and type; a body it cannot parse is dropped */
		}
		if (parsed.type == MSG_TYPE_TIME_BEACON) {
			/* the swarm's clock is the base station's: a beacon from anyone else (a robot
			 * gone wrong, a forged packet) is not taken */
			if (m.sender_id == FW_BASE_STATION_ID) {
				beacon_take(robot, &m, &parsed);
			}
		} else if (robot->mission->on_message != NULL) {
			robot->mission->on_message(robot, &m, &parsed, now_us);
		}
	}
	(void)link_inbox_release(&robot->comms.link);
}

/* A random 0..n-1 from the listens' own xorshift32 (Marsaglia 2003). */
static uint32_t listen_random(struct fw_comms *c, uint32_t n)
{
	uint32_t x = c->prng;

	x ^= x << 13;
	x ^= x >> 17;
	x ^= x << 5;
	c->prng = x;
	return x % n;
}

/* When the radio is idle and the link has a packet due, it goes out; listening before talking,
 * after a random listen, a busy channel (RPD, or a packet heard within FW_LBT_HOLD_US) sends
 * the link into its random backoff instead. */
static void transmit_next(struct fw_robot *robot, uint64_t now_us, uint64_t *wake_us)
{
	struct fw_comms *c = &robot->comms;
	struct fw_devices *d = &robot->dev;
	struct link_packet pkt;
	uint64_t wake = FW_WAKE_NEVER;
	bool busy = false;

	if (c->in_flight || !fw_devices_radio_idle(d)) {
		return;
	}
	int32_t rc = link_packet_due(&c->link, now_us, &wake);
	if (rc != FW_OK) {
		/* nothing due now (a floor, a backoff, a NACK postponed): the listen drawn for it is
		 * not this one's to use; the packet due next listens anew */
		c->look_us = FW_WAKE_NEVER;
	}
	if (rc == FW_OK && c->listen_first) {
		if (c->look_us == FW_WAKE_NEVER) {
			c->look_us = now_us + listen_random(c, FW_LBT_LISTEN_US + 1u);
		}
		if (now_us < c->look_us) {
			*wake_us = c->look_us < *wake_us ? c->look_us : *wake_us;
			return;
		}
		rc = fw_devices_radio_carrier(d, now_us, &busy, &wake); /* BUSY: not valid yet */
		busy = busy || (c->heard_us != FW_WAKE_NEVER && now_us < c->heard_us + FW_LBT_HOLD_US);
		if (rc == FW_OK) {
			c->look_us = FW_WAKE_NEVER; /* this look is taken: the next one listens anew */
		}
	}
	if (rc == FW_OK) {
		c->busy_looks += busy ? 1u : 0u;
		rc = link_next_packet(&c->link, now_us, busy, &pkt, &wake);
	}
	if (rc != FW_OK) {
		*wake_us = wake < *wake_us ? wake : *wake_us;
		return; /* nothing due, a backoff, or the radio failed (the fault policy judges) */
	}
	rc = fw_devices_radio_send(d, pkt.dest, pkt.ack != 0u, pkt.data, pkt.len, now_us);
	if (rc != FW_OK) {
		(void)link_tx_done(&c->link, rc, now_us);
		return;
	}
	c->in_flight = true;
	*wake_us = d->radio_wake_us < *wake_us ? d->radio_wake_us : *wake_us;
}

/* The radio failed: nothing in the outbox can go out any more. Every message still waiting
 * or repairing fails at once, so that whoever waits for one (listen's share phase) goes on
 * instead of waiting for ever. */
static void radio_lost(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_comms *c = &robot->comms;
	uint32_t aborted = 0u;

	if (c->in_flight) {
		c->in_flight = false;
		(void)link_tx_done(&c->link, robot->dev.fault[FW_DEVICE_RADIO], now_us);
	}
	if (c->radio_lost) {
		return;
	}
	c->radio_lost = true;
	(void)link_abort_all(&c->link, &aborted);
	(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: radio failed, %u messages dropped",
		       robot->cfg.robot_id, aborted);
}

int32_t fw_comms_service(struct fw_robot *robot, uint64_t now_us, uint64_t *wake_us)
{
	struct fw_comms *c = &robot->comms;
	struct fw_devices *d = &robot->dev;
	struct fw_rx_packet rx;
	uint64_t wake = FW_WAKE_NEVER;

	while (fw_devices_packet_take(d, &rx)) {
		c->heard_us = rx.rx_us;
		(void)link_receive(&c->link, rx.pkt.data, rx.pkt.len, rx.rx_us);
	}
	if (d->tx_finished) {
		d->tx_finished = false;
		if (c->in_flight) {
			c->in_flight = false;
			(void)link_tx_done(&c->link, d->tx_status, now_us);
		}
	}
	if ((d->failed & (1u << FW_DEVICE_RADIO)) != 0u) {
		radio_lost(robot, now_us);
	}
	int32_t rc = link_poll(&c->link, now_us, &wake);
	if (rc != FW_OK) {
		return rc;
	}
	/* "Now" means a packet could go: whether and when it does is transmit_next()'s to say
	 * (the radio may be busy, the channel not sensed yet). */
	if (wake > now_us) {
		*wake_us = wake < *wake_us ? wake : *wake_us;
	}
	inbox_drain(robot, now_us);
	transmit_next(robot, now_us, wake_us);
	return FW_OK;
}

int32_t fw_comms_send(struct fw_robot *robot, uint8_t dest, const struct msg *m, uint8_t *buf,
		      uint16_t cap, uint8_t *id)
{
	uint16_t len = 0u;
	int32_t rc = msg_pack(m, buf, cap, &len);

	if (rc == FW_OK) {
		rc = link_send(&robot->comms.link, dest, buf, len, robot->last_now_us, id);
	}
	return rc;
}

int32_t fw_comms_swarm_us(const struct fw_comms *c, uint64_t local_us, uint64_t *swarm_us)
{
	return timesync_local_to_swarm(&c->clock, local_us, swarm_us);
}

int32_t fw_comms_local_us(const struct fw_comms *c, uint64_t swarm_us, uint64_t *local_us)
{
	return timesync_swarm_to_local(&c->clock, swarm_us, local_us);
}

int32_t fw_comms_report_get(const struct fw_robot *robot, struct fw_comms_report *report)
{
	if (robot == NULL || robot->magic != FW_ROBOT_MAGIC || report == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	const struct fw_comms *c = &robot->comms;
	*report = (struct fw_comms_report){.beacons = c->beacons, .busy_looks = c->busy_looks};
	(void)link_stats_get(&c->link, &report->link);
	(void)timesync_state_get(&c->clock, &report->clock);
	return FW_OK;
}
