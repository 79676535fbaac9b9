/*
 * The listen mission (see missions/listen.h): boot, synchronise, then for each round record at
 * the swarm-wide instant, process, share; finally collect the others' records.
 */
#include "missions/listen.h"

#include <stddef.h>

#include "core/robot.h"
#include "missions/mission.h"
#include "swarmfw/fft.h"
#include "swarmfw/status.h"
#include "swarmfw/window.h"

/* Beacons the clock must have taken before a swarm-wide instant means anything. */
#define SYNC_BEACONS_MIN 2u
/* A round's record is shared this long after it ended (nominal): every robot has processed
 * its own by then (3.2 M cycles, 67 ms, at 48 MHz), so the slots of the robots that share in
 * turn begin together. */
#define SHARE_MARGIN_US 200000u
/* Position requests to the base station: one every so long, for at most so long. */
#define LOCATE_PERIOD_US 200000u
#define LOCATE_WINDOW_US 2000000u
#define LOCATE_SLOTS 10u

uint32_t fw_record_samples(const struct fw_config *cfg, const struct mpu6050_rate *rate)
{
	uint64_t samples = ((uint64_t)cfg->imu.record_duration_ms * 1000u + rate->period_us - 1u) /
			   rate->period_us;
	return samples > DSP_RECORD_MAX_SAMPLES ? DSP_RECORD_MAX_SAMPLES + 1u : (uint32_t)samples;
}

int32_t fw_bands_plan_make(const struct fw_config *cfg, const struct mpu6050_rate *rate,
			   struct bands_plan *plan, uint32_t *nfft)
{
	struct bands_config bands_cfg = {.count = cfg->bands.count, .sample_rate_mhz = rate->rate_mhz};

	for (uint32_t i = 0; i < cfg->bands.count && i < BANDS_MAX; i++) {
		bands_cfg.centre_mhz[i] = cfg->bands.centre_mhz[i];
		bands_cfg.width_mhz[i] = cfg->bands.width_mhz[i];
	}
	int32_t rc = dsp_rfft_length(fw_record_samples(cfg, rate), nfft);
	if (rc == FW_OK) {
		rc = bands_plan_init(plan, &bands_cfg, *nfft);
	}
	return rc;
}

static int32_t listen_init(struct fw_robot *robot)
{
	robot->m.listen = (struct fw_listen){.processed = 0u};
	return FW_OK;
}

/* ---- the records held ---------------------------------------------------------------------- */

static void held_add(struct fw_listen *l, uint8_t sender, uint8_t round)
{
	uint8_t bit = (uint8_t)(1u << round);

	if ((l->held[sender] & bit) == 0u) {
		l->held[sender] |= bit;
		l->held_count++;
	}
}

static uint32_t records_expected(const struct fw_config *cfg)
{
	return cfg->listen.rounds * cfg->swarm_size;
}

/* A band record heard: the link checked its CRC, msg_parse its bands. */
static void listen_on_message(struct fw_robot *robot, const struct link_message *raw,
			      const struct msg *m, uint64_t now_us)
{
	struct fw_listen *l = &robot->m.listen;

	(void)now_us;
	if (m->type == MSG_TYPE_POSITION_REPLY && raw->sender_id == FW_BASE_STATION_ID &&
	    m->u.position_reply.robot_id == robot->cfg.robot_id) {
		if (!fw_position_on_plate(&robot->cfg, m->u.position_reply.x_mm, m->u.position_reply.y_mm)) {
			(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: fix (%d, %d) mm off the plate refused",
				       robot->cfg.robot_id, m->u.position_reply.x_mm, m->u.position_reply.y_mm);
			return;
		}
		l->x_mm = m->u.position_reply.x_mm;
		l->y_mm = m->u.position_reply.y_mm;
		l->located = 1u;
		return;
	}
	if (m->type != MSG_TYPE_BAND_RECORD || m->u.band_record.record_seq >= robot->cfg.listen.rounds ||
	    raw->sender_id >= robot->cfg.swarm_size) {
		return;
	}
	held_add(l, raw->sender_id, (uint8_t)m->u.band_record.record_seq);
}

/* ---- phase: wait for the IMU to boot (the device layer boots it) ---------------------------- */

static int32_t imu_wait_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	(void)now_us;
	(void)ctx;
	return fw_devices_imu_ready(&robot->dev) ? FW_PHASE_NEXT : FW_PHASE_STAY;
}

/* ---- phase: synchronise the clock, learn the position --------------------------------------- */

static bool clock_synced(const struct fw_robot *robot)
{
	return robot->comms.beacons >= SYNC_BEACONS_MIN;
}

/* The local time of swarm time `swarm_us`; without a synchronised clock (no radio, no base
 * station) the robot's own clock stands in for the swarm's. */
static uint64_t local_of(const struct fw_robot *robot, uint64_t swarm_us)
{
	uint64_t local = swarm_us;

	if (clock_synced(robot)) {
		(void)fw_comms_local_us(&robot->comms, swarm_us, &local);
	}
	return local;
}

/* The swarm time of local time `local_us`, for time stamps: the clock's best estimate, even
 * from one beacon (its offset without a drift: 30 ppm is 30 us a second since), which beats
 * the robot's own clock (off by up to its whole offset); that only before the first beacon. */
static uint64_t swarm_of(const struct fw_robot *robot, uint64_t local_us)
{
	uint64_t swarm = local_us;

	if (fw_comms_swarm_us(&robot->comms, local_us, &swarm) != FW_OK) {
		swarm = local_us;
	}
	return swarm;
}

static int32_t sync_entry(struct fw_robot *robot, uint64_t now_us)
{
	/* Robots boot together: their first requests, at one instant, would collide (and their
	 * retries 200 ms later again); each asks first in its slot of the period, by id. */
	uint64_t slot_us = LOCATE_PERIOD_US / LOCATE_SLOTS;

	robot->m.listen.ph.sync.until_us = now_us + LOCATE_WINDOW_US;
	robot->m.listen.ph.sync.next_us = now_us + (uint64_t)(robot->cfg.robot_id % LOCATE_SLOTS) * slot_us;
	return FW_OK;
}

static void locate_ask(struct fw_robot *robot, uint64_t now_us, uint64_t *wake_us)
{
	struct fw_listen *l = &robot->m.listen;
	uint8_t buf[MSG_SINGLE_MAX_BYTES];

	if (l->located != 0u || now_us >= l->ph.sync.until_us) {
		return;
	}
	if (now_us >= l->ph.sync.next_us) {
		struct msg m = {.type = MSG_TYPE_POSITION_REQUEST,
				.u.position_request = {.seq = l->locate_seq++}};
		(void)fw_comms_send(robot, FW_BASE_STATION_ID, &m, buf, sizeof(buf), NULL);
		l->ph.sync.next_us = now_us + LOCATE_PERIOD_US;
	}
	*wake_us = l->ph.sync.next_us < *wake_us ? l->ph.sync.next_us : *wake_us;
}

static int32_t sync_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	const uint64_t first_us = (uint64_t)robot->cfg.listen.first_record_ms * 1000u;

	locate_ask(robot, now_us, &ctx->wake_us);
	/* The first record waits for the clock; without one, for the robot's own first_record. */
	if ((clock_synced(robot) && robot->m.listen.located != 0u) || now_us >= first_us) {
		return FW_PHASE_NEXT;
	}
	uint64_t wake = now_us + LOCATE_PERIOD_US;
	ctx->wake_us = wake < ctx->wake_us ? wake : ctx->wake_us;
	return FW_PHASE_STAY;
}

static void wake_lower(struct fw_phase_ctx *ctx, uint64_t wake_us)
{
	ctx->wake_us = wake_us < ctx->wake_us ? wake_us : ctx->wake_us;
}

/* ---- sharing in turn ------------------------------------------------------------------------ */

/* Robots that finish their records at one swarm instant and broadcast at once collide, and a
 * record no receiver got a fragment of cannot be NACKed: it is lost. So each robot's record
 * waits for its slot: robot i's starts SHARE_MARGIN_US + i slots after the round's record
 * ended (swarm time, the same instant on every robot), each slot listen.share_slot_ms or
 * less, so that the swarm's slots fit into a period. */
static uint64_t share_slot_us(const struct fw_config *cfg)
{
	uint64_t slot = (uint64_t)cfg->listen.share_slot_ms * 1000u;
	uint64_t fit = (uint64_t)cfg->listen.period_ms * 1000u / (cfg->swarm_size > 0u ? cfg->swarm_size : 1u);

	return slot < fit ? slot : fit;
}

static bool radio_failed(const struct fw_robot *robot)
{
	return (robot->dev.failed & (1u << FW_DEVICE_RADIO)) != 0u;
}

/* The previous round's record may wait for its slot or still be repaired: its buffer is
 * reused only once it is out of the outbox. Without a radio nothing will go out: the comms
 * layer failed the outbox (fw_comms_service), and a record still waiting for its slot stays
 * unsent. */
static bool sharing_done(const struct fw_robot *robot)
{
	const struct fw_listen *l = &robot->m.listen;
	uint32_t state = LINK_MSG_FREE;

	if (radio_failed(robot)) {
		return true;
	}
	if (l->share_pending != 0u) {
		return false;
	}
	if (l->sharing == 0u ||
	    link_message_state(&robot->comms.link, l->share_id, &state) != FW_OK) {
		return true;
	}
	return state != LINK_MSG_QUEUED && state != LINK_MSG_SENDING && state != LINK_MSG_REPAIR_WAIT;
}

/* The previous round's record is not shared after all (the radio failed, or its broadcast
 * outran the deadline): out of the outbox, so that its buffer can be reused. */
static void share_give_up(struct fw_robot *robot)
{
	struct fw_listen *l = &robot->m.listen;

	if (l->share_pending == 0u && (l->sharing == 0u || sharing_done(robot))) {
		return;
	}
	(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: record %u not shared (%s)",
		       robot->cfg.robot_id, l->share_round, radio_failed(robot) ? "no radio" : "late");
	if (l->sharing != 0u) {
		(void)link_abort(&robot->comms.link, l->share_id);
	}
	l->share_pending = 0u;
	l->sharing = 0u;
}

/* The pending record goes into the outbox once its slot has come. Its time stamp is converted
 * to swarm time then, on the clock as it stands (a robot that missed the first beacons has
 * synchronised since, in most cases): what the band record says is what the report says. */
static void share_send_due(struct fw_robot *robot, uint64_t now_us, uint64_t *wake_us)
{
	struct fw_listen *l = &robot->m.listen;
	uint32_t r = l->share_round;
	uint16_t len = 0u;

	if (l->share_pending == 0u) {
		return;
	}
	if (radio_failed(robot)) {
		share_give_up(robot);
		return;
	}
	if (now_us < l->share_at_local_us) {
		*wake_us = l->share_at_local_us < *wake_us ? l->share_at_local_us : *wake_us;
		return;
	}
	l->share_pending = 0u;
	l->report.first_sample_swarm_us[r] = swarm_of(robot, l->first_sample_local_us[r]);
	/* The bands are packed where the message carries them: msg_pack then leaves them there. */
	struct msg m = {.type = MSG_TYPE_BAND_RECORD,
			.u.band_record = {.start_us = l->report.first_sample_swarm_us[r], .x_mm = l->x_mm,
					  .y_mm = l->y_mm, .record_seq = (uint16_t)r,
					  .bands = &l->packed[MSG_BAND_RECORD_PREFIX_BYTES],
					  .bands_len = l->share_bands_len}};
	int32_t rc = msg_pack(&m, l->packed, sizeof(l->packed), &len);
	if (rc == FW_OK) {
		rc = link_send(&robot->comms.link, LINK_DEST_BROADCAST, l->packed, len, now_us, &l->share_id);
	}
	l->sharing = rc == FW_OK ? 1u : 0u;
	if (rc != FW_OK) {
		(void)hal_logf(&robot->hal, HAL_LOG_WARNING, "robot %u: record %u not shared (%d)",
			       robot->cfg.robot_id, r, rc);
	}
}

/* ---- phase: record, from the round's swarm-wide instant ------------------------------------ */

static int32_t record_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_listen *l = &robot->m.listen;
	const struct fw_listen_config *c = &robot->cfg.listen;

	(void)now_us;
	l->start_swarm_us = ((uint64_t)c->first_record_ms + (uint64_t)l->round * c->period_ms) * 1000u;
	l->ph.record.start_local_us = local_of(robot, l->start_swarm_us);
	l->ph.record.wake_us = FW_WAKE_NEVER;
	return FW_OK;
}

/* The record is full: the swarm time of its sample 0 (the MPU6050's DATA_RDY edge, see
 * swarmfw/mpu6050.h) as the clock stands now; converted again when the record goes out. */
static void record_stamp(struct fw_robot *robot)
{
	struct fw_listen *l = &robot->m.listen;
	struct fw_listen_report *rep = &l->report;
	const struct mpu6050_record *rec = &robot->dev.imu.rec;

	if (l->round >= FW_LISTEN_ROUNDS_MAX) {
		return;
	}
	l->first_sample_local_us[l->round] = rec->first_sample_us;
	rep->first_sample_swarm_us[l->round] = swarm_of(robot, rec->first_sample_us);
	rep->rounds_recorded = l->round + 1u;
	if (rec->stamp == MPU6050_STAMP_EXACT) {
		rep->stamps_exact |= 1u << l->round;
	} else {
		rep->stamps_exact &= ~(1u << l->round);
	}
}

static int32_t record_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_listen *l = &robot->m.listen;

	share_send_due(robot, now_us, &ctx->wake_us); /* the previous round's, in its slot */
	if (robot->dev.imu.state != MPU6050_STATE_RECORDING) {
		if (now_us < l->ph.record.start_local_us) {
			wake_lower(ctx, l->ph.record.start_local_us);
			return FW_PHASE_STAY;
		}
		int32_t rc = fw_sampling_record_begin(robot, &l->report, &l->ph.record.wake_us, now_us);
		if (rc != FW_OK) {
			return rc;
		}
	}
	int32_t rc = fw_sampling_record_poll(robot, &l->ph.record.wake_us, now_us, ctx->irq_bits,
					     &ctx->wake_us);
	if (rc == FW_ERR_BUSY) {
		return FW_PHASE_STAY;
	}
	if (rc != FW_OK) {
		return rc;
	}
	record_stamp(robot);
	return FW_PHASE_NEXT; /* the record is in RAM once this step's FIFO reads are over */
}

/* ---- phase: mean removal, window, FFT, bands (missions/sampling.h) -------------------------- */

static int32_t process_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_listen *l = &robot->m.listen;

	return fw_sampling_process_begin(robot, &l->ph.process, &l->stage, &l->report, now_us);
}

static int32_t process_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_listen *l = &robot->m.listen;
	int32_t rc = fw_sampling_process_step(robot, &l->ph.process, &l->stage, &l->report, &l->bands,
					      NULL, ctx->work);

	if (rc == FW_ERR_BUSY) {
		ctx->wake_us = now_us; /* more to do: at once, once this step's CPU time is spent */
		return FW_PHASE_STAY;
	}
	return rc == FW_OK ? FW_PHASE_NEXT : rc;
}

/* ---- phase: share --------------------------------------------------------------------------- */

/* The band record is ready: the step that finished it is over (record_end_us and ready_us are
 * both the start of the step after, so their difference is the CPU time processing took). */
static int32_t share_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_listen *l = &robot->m.listen;
	struct fw_listen_report *rep = &l->report;

	rep->ready_us = now_us;
	l->processed = 1u;
	/* The previous round's record went out in its slot, during this round's record: a period
	 * on, a broadcast still unfinished (a repair that never ends, a radio that hangs) is
	 * given up, so that this round's record can take its buffer. */
	l->ph.share_until_us = now_us + (uint64_t)robot->cfg.listen.period_ms * 1000u;
	(void)hal_logf(&robot->hal, HAL_LOG_INFO,
		       "robot %u: record %u of %u samples at %u mHz done, band record %u bytes",
		       robot->cfg.robot_id, l->round, rep->samples, rep->sample_rate_mhz,
		       rep->record_bytes);
	return FW_OK;
}

static int32_t share_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_listen *l = &robot->m.listen;
	uint8_t *bands = &l->packed[MSG_BAND_RECORD_PREFIX_BYTES];
	uint32_t bands_len = 0u;

	share_send_due(robot, now_us, &ctx->wake_us);
	if (!sharing_done(robot) && now_us < l->ph.share_until_us) {
		uint64_t wake = now_us + LOCATE_PERIOD_US;
		wake_lower(ctx, wake < l->ph.share_until_us ? wake : l->ph.share_until_us);
		return FW_PHASE_STAY;
	}
	share_give_up(robot);
	/* The bands go where the message will carry them; the message is packed in its slot. */
	int32_t rc = bands_record_pack(&l->bands, bands, BANDS_PACKED_MAX_BYTES, &bands_len);
	if (rc != FW_OK) {
		return rc;
	}
	held_add(l, (uint8_t)robot->cfg.robot_id, (uint8_t)l->round);
	uint64_t slot_us = share_slot_us(&robot->cfg);
	uint64_t slots_swarm_us = l->start_swarm_us + (uint64_t)robot->cfg.imu.record_duration_ms * 1000u +
				  SHARE_MARGIN_US; /* the round's first slot */
	/* Without a radio the record is kept, not shared: the fault policy made that a degradation. */
	if (!radio_failed(robot)) {
		uint64_t at_swarm_us = slots_swarm_us + (uint64_t)robot->cfg.robot_id * slot_us;
		l->share_bands_len = (uint16_t)bands_len;
		l->share_round = l->round;
		l->share_pending = 1u;
		l->share_at_local_us = slot_us == 0u ? now_us : local_of(robot, at_swarm_us);
		share_send_due(robot, now_us, &ctx->wake_us);
	}
	l->round++;
	if (l->round < robot->cfg.listen.rounds) {
		ctx->next = 2u; /* the next round's record */
	} else {
		/* The wait for the others' records runs from the end of the swarm's last slot. */
		uint64_t end_us = slot_us == 0u ? now_us
				: local_of(robot, slots_swarm_us + (uint64_t)robot->cfg.swarm_size * slot_us);
		uint64_t from_us = end_us > now_us ? end_us : now_us;
		l->ph.collect_until_us = from_us + (uint64_t)robot->cfg.listen.timeout_ms * 1000u;
	}
	return FW_PHASE_NEXT;
}

/* ---- phase: collect the others' records ----------------------------------------------------- */

static int32_t collect_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_listen *l = &robot->m.listen;

	share_send_due(robot, now_us, &ctx->wake_us);
	if ((l->held_count >= records_expected(&robot->cfg) && sharing_done(robot)) ||
	    now_us >= l->ph.collect_until_us) {
		(void)hal_logf(&robot->hal, HAL_LOG_INFO, "robot %u: holds %u of the swarm's %u records",
			       robot->cfg.robot_id, l->held_count, records_expected(&robot->cfg));
		return FW_PHASE_DONE;
	}
	uint64_t wake = now_us + LOCATE_PERIOD_US;
	wake = wake < l->ph.collect_until_us ? wake : l->ph.collect_until_us;
	ctx->wake_us = wake < ctx->wake_us ? wake : ctx->wake_us;
	return FW_PHASE_STAY;
}

static const struct fw_phase listen_phases[] = {
	{.name = "imu_boot", .needs = FW_NEEDS(FW_DEVICE_IMU), .next = 1u, .entry = NULL,
	 .step = imu_wait_step},
	{.name = "sync", .needs = 0u, .next = 2u, .entry = sync_entry, .step = sync_step},
	{.name = "record", .needs = FW_NEEDS(FW_DEVICE_IMU), .next = 3u, .entry = record_entry,
	 .step = record_step},
	{.name = "process", .needs = 0u, .next = 4u, .entry = process_entry, .step = process_step},
	{.name = "share", .needs = 0u, .next = 5u, .entry = share_entry, .step = share_step},
	{.name = "collect", .needs = 0u, .next = 5u, .entry = NULL, .step = collect_step},
};

const struct fw_mission fw_mission_listen = {
	.name = "listen",
	.phases = listen_phases,
	.phase_count = sizeof(listen_phases) / sizeof(listen_phases[0]),
	.init = listen_init,
	.on_message = listen_on_message,
};

int32_t fw_listen_report_get(const struct fw_robot *robot, struct fw_listen_report *report,
			     struct bands_record *bands)
{
	if (robot == NULL || robot->magic != FW_ROBOT_MAGIC || report == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (robot->cfg.mission != FW_MISSION_LISTEN || robot->m.listen.processed == 0u) {
		return FW_ERR_STATE;
	}
	*report = robot->m.listen.report;
	if (bands != NULL) {
		*bands = robot->m.listen.bands;
	}
	return FW_OK;
}
