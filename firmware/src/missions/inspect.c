/*
 * The inspect mission (see missions/inspect.h): the explore mission's phases, with three of
 * its own between them, the estimation at the end, and the reference robot's phases.
 *
 *   rover:     imu_boot -> sync -> settle -> slot -> record -> process -> values -> share ->
 *              select -> (explore's navigation) -> ... -> settle ...
 *              select (no target) or slot (explore_ms reached) -> wait_end -> estimate -> report
 *   reference: imu_boot -> ref_sync -> ref_wait -> ref_record -> ref_process -> ref_share ->
 *              ref_wait ... until explore_ms, then done
 *
 * The explore phases keep their indices (explore.c's enum): they choose their successors by
 * index (ctx->next), so the inspect table holds them at the same places and adds its own after.
 */
#include "missions/inspect.h"

#include <stddef.h>
#include <string.h>

#include "core/robot.h"
#include "missions/mission.h"
#include "swarmfw/modal.h"
#include "swarmfw/prior_table.h"
#include "swarmfw/status.h"

enum inspect_phase {
	/* explore.c's, in its order */
	PH_IMU_BOOT = 0,
	PH_SYNC,
	PH_SETTLE,
	PH_RECORD,
	PH_PROCESS,
	PH_SHARE,
	PH_SELECT,
	PH_AIM,
	PH_DRIVE,
	PH_AVOID_TURN,
	PH_AVOID_DRIVE,
	PH_BACKOFF,
	PH_LOCATE,
	EXPLORE_PHASES,
	/* the rover's own */
	PH_SLOT = EXPLORE_PHASES,
	PH_VALUES,
	PH_WAIT_END,
	PH_ESTIMATE,
	PH_REPORT,
	/* the reference's */
	PH_REF_SYNC,
	PH_REF_WAIT,
	PH_REF_RECORD,
	PH_REF_PROCESS,
	PH_REF_SHARE,
	PH_COUNT,
};

/* Beacons before swarm time means anything, and how long the reference waits for them. */
#define SYNC_BEACONS_MIN 2u
#define SYNC_WINDOW_US 5000000u
/* The reference shares a slot's record this long after it ended (its processing is done by
 * then), and a rover waits this long after its record for the reference's one at most. */
#define REF_SHARE_MARGIN_US 200000u
#define VALUES_WAIT_US 4000000u
/* Cycles of copying a byte (memmove, memcpy on the M0+: a load and a store per word). */
#define COPY_CYCLES_PER_BYTE 1u
#define COPY_FIXED_CYCLES 200u

/* The explore phases find their state at robot->m.explore: a rover's must lie there. */
_Static_assert(offsetof(struct fw_inspect, u.rover.explore) == 0, "explore state first");

static struct fw_inspect_rover *rover(struct fw_robot *robot)
{
	return &robot->m.inspect.u.rover;
}

static struct fw_inspect_reference *ref(struct fw_robot *robot)
{
	return &robot->m.inspect.u.ref;
}

static bool is_reference(const struct fw_robot *robot)
{
	return robot->cfg.robot_id == INSPECT_REFERENCE_ID;
}

static uint64_t earliest(uint64_t a, uint64_t b)
{
	return a < b ? a : b;
}

static bool clock_synced(const struct fw_robot *robot)
{
	return robot->comms.beacons >= SYNC_BEACONS_MIN;
}

/* Swarm time of local time `local_us` (the robot's own clock before the first beacon). */
static uint64_t swarm_of(const struct fw_robot *robot, uint64_t local_us)
{
	uint64_t swarm = local_us;

	if (fw_comms_swarm_us(&robot->comms, local_us, &swarm) != FW_OK) {
		swarm = local_us;
	}
	return swarm;
}

static uint64_t local_of(const struct fw_robot *robot, uint64_t swarm_us)
{
	uint64_t local = swarm_us;

	if (fw_comms_local_us(&robot->comms, swarm_us, &local) != FW_OK) {
		local = swarm_us;
	}
	return local;
}

static uint64_t explore_end_swarm_us(const struct fw_config *cfg)
{
	return (uint64_t)cfg->inspect.explore_ms * 1000u;
}

static uint64_t record_us(const struct fw_config *cfg)
{
	return (uint64_t)cfg->imu.record_duration_ms * 1000u;
}

/* Slot k of the reference estimator starts at first_ms + k slot_ms (swarm time). */
static uint64_t slot_start_us(const struct fw_config *cfg, uint32_t k)
{
	return ((uint64_t)cfg->inspect.first_ms + (uint64_t)k * cfg->inspect.slot_ms) * 1000u;
}

/* The first slot that starts at or after swarm time t. */
static uint32_t slot_at_or_after(const struct fw_config *cfg, uint64_t t_us)
{
	const uint64_t first = slot_start_us(cfg, 0u);
	const uint64_t period = (uint64_t)cfg->inspect.slot_ms * 1000u;

	if (t_us <= first) {
		return 0u;
	}
	return (uint32_t)((t_us - first + period - 1u) / period);
}

/* dt = t_a - t_r wrapped into (-grid / 2, grid / 2] (signed, us). */
static int32_t wrapped_dt_us(uint64_t t_a, uint64_t t_r, uint64_t grid)
{
	const int64_t d = (int64_t)(t_a - t_r);
	int64_t r = d % (int64_t)grid;

	if (r > (int64_t)grid / 2) {
		r -= (int64_t)grid;
	} else if (r <= -(int64_t)grid / 2) {
		r += (int64_t)grid;
	}
	return (int32_t)r;
}

static uint64_t timing_grid_us(const struct fw_config *cfg)
{
	return cfg->inspect.estimator == FW_ESTIMATOR_FDD ? INSPECT_FDD_GRID_US
							  : (uint64_t)cfg->inspect.slot_ms * 1000u;
}

/* ---- init and messages ---------------------------------------------------------------------- */

static int32_t inspect_init(struct fw_robot *robot)
{
	const struct fw_mission *ex = &fw_mission_explore;

	/* the explore phases are used by index: the table must be the one this file knows */
	if (ex->phase_count != EXPLORE_PHASES || strcmp(ex->phases[PH_SETTLE].name, "settle") != 0 ||
	    strcmp(ex->phases[PH_SELECT].name, "select") != 0 ||
	    strcmp(ex->phases[PH_LOCATE].name, "locate") != 0) {
		return FW_ERR_STATE;
	}
	robot->m.inspect = (struct fw_inspect){.u.rover.est_status = FW_ERR_BUSY};
	if (is_reference(robot)) {
		ref(robot)->bands.count = 0u;
		return FW_OK;
	}
	struct fw_inspect_rover *r = rover(robot);
	int32_t rc = ex->init(robot);
	if (rc == FW_OK) {
		rc = mode_samples_init(&r->samples, robot->cfg.bands.count);
	}
	r->est_status = FW_ERR_BUSY;
	r->rep.est_status = FW_ERR_BUSY;
	return rc;
}

/* num / den in ppm for the reports, 0 where it is undefined; clamped in float first (a float
 * out of int32's range converts differently on the host and on the target's soft float). */
static int32_t ppm_of(float num, float den)
{
	const float ppm = den != 0.0f ? 1e6f * num / den : 0.0f;

	if (!(ppm == ppm)) {
		return 0;
	}
	return ppm > 2e9f ? 2000000000 : (ppm < -2e9f ? -2000000000 : (int32_t)ppm);
}

/* A heard sample's values join the store (its position joins the explore store too). */
static void sample_heard(struct fw_robot *robot, const struct msg_sample *s)
{
	struct fw_inspect_rover *r = rover(robot);

	if (r->estimating != 0u) {
		r->rep.samples_late++;
		return;
	}
	const struct fw_navigation_config *n = &robot->cfg.navigation;
	if (s->modes != robot->cfg.bands.count || s->x_mm < -FW_FIX_MARGIN_MM || s->y_mm < -FW_FIX_MARGIN_MM ||
	    s->x_mm > (int32_t)n->plate_x_mm + FW_FIX_MARGIN_MM ||
	    s->y_mm > (int32_t)n->plate_y_mm + FW_FIX_MARGIN_MM) {
		r->rep.samples_refused++; /* another plan's, or a position no robot on the plate has */
		return;
	}
	const bool valued = s->mant[0] != INSPECT_NO_VALUE;
	if (mode_samples_add(&r->samples, s->x_mm, s->y_mm, s->exp, valued ? s->mant : NULL, NULL) !=
	    FW_OK) {
		r->rep.samples_refused++;
	}
}

/* The reference's band record: copied into the arena when the rover waits for it. */
static void reference_heard(struct fw_robot *robot, const struct msg_band_record *b)
{
	struct fw_inspect_rover *r = rover(robot);
	void *p = NULL;

	r->rep.reference_records_heard++;
	if (robot->phase != PH_VALUES || r->values_stage != 0u || r->ref_ready != 0u) {
		return;
	}
	if (robot->cfg.inspect.estimator == FW_ESTIMATOR_REFERENCE && b->record_seq != (r->slot & 0xFFFFu)) {
		return; /* another slot's */
	}
	const int32_t dt = wrapped_dt_us(r->first_swarm_us, b->start_us, timing_grid_us(&robot->cfg));
	uint32_t mark = 0u;
	if (arena_mark(&robot->arena, &mark) != FW_OK ||
	    arena_alloc(&robot->arena, b->bands_len, 4u, &p) != FW_OK) {
		r->rep.values_failed++;
		return;
	}
	memcpy(p, b->bands, b->bands_len);
	work_charge(&robot->cpu.work, COPY_FIXED_CYCLES + COPY_CYCLES_PER_BYTE * b->bands_len);
	r->ref_copy = (int16_t *)p;
	r->rep.last_dt_us = dt;
	struct modal_bins own;
	struct modal_bins other;
	int32_t rc = modal_bins_of_packed((const uint8_t *)p, b->bands_len, &other);
	if (rc == FW_OK) {
		rc = modal_bins_of_spectrum(&r->explore.proc.bands.plan, robot->dev.imu.rec.buf,
					    r->explore.spectrum_exp, &own);
	}
	if (rc == FW_OK) {
		/* the own bins were compacted to the arena's start, band after band */
		const int16_t *at = robot->dev.imu.rec.buf;
		for (uint32_t i = 0; i < own.count; i++) {
			own.bins[i] = at;
			at += 2u * own.bin_count[i];
		}
		rc = modal_job_begin(r->modal, &own, &other, robot->dev.imu.rate.rate_mhz, dt);
	}
	if (rc != FW_OK) {
		/* the copy goes: a reference that keeps failing (fdd re-broadcasts every share_ms)
		 * must not fill the arena */
		(void)arena_release(&robot->arena, mark);
		r->ref_copy = NULL;
		r->rep.values_failed++;
		r->rep.last_values_status = rc;
		return;
	}
	r->ref_ready = 1u;
}

static void inspect_on_message(struct fw_robot *robot, const struct link_message *raw,
			       const struct msg *m, uint64_t now_us)
{
	if (is_reference(robot)) {
		return;
	}
	if (m->type == MSG_TYPE_BAND_RECORD) {
		if (raw->sender_id == INSPECT_REFERENCE_ID) {
			reference_heard(robot, &m->u.band_record);
		}
		return;
	}
	fw_mission_explore.on_message(robot, raw, m, now_us);
	if (m->type == MSG_TYPE_SAMPLE && raw->sender_id != robot->cfg.robot_id &&
	    raw->sender_id != INSPECT_REFERENCE_ID && raw->sender_id < robot->cfg.swarm_size) {
		sample_heard(robot, &m->u.sample);
	}
}

/* ---- the explore phases, by index ------------------------------------------------------------ */

static int32_t explore_entry(struct fw_robot *robot, uint64_t now_us)
{
	const struct fw_phase *p = &fw_mission_explore.phases[robot->phase];

	return p->entry != NULL ? p->entry(robot, now_us) : FW_OK;
}

static int32_t explore_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	return fw_mission_explore.phases[robot->phase].step(robot, now_us, ctx);
}

/* After every leg (the motors are off): past explore_ms the exploration ends here. */
static int32_t locate_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	int32_t rc = explore_step(robot, now_us, ctx);

	if (rc == FW_PHASE_NEXT && swarm_of(robot, now_us) >= explore_end_swarm_us(&robot->cfg)) {
		ctx->next = PH_WAIT_END;
	}
	return rc;
}

/* Phase 0 of both roles. */
static int32_t boot_entry(struct fw_robot *robot, uint64_t now_us)
{
	return is_reference(robot) ? FW_OK : explore_entry(robot, now_us);
}

static int32_t boot_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	if (!is_reference(robot)) {
		return explore_step(robot, now_us, ctx);
	}
	ctx->next = PH_REF_SYNC;
	return fw_devices_imu_ready(&robot->dev) ? FW_PHASE_NEXT : FW_PHASE_STAY;
}

/* No target left: the exploration is over; the estimation waits for the others' samples. */
static int32_t select_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	int32_t rc = explore_step(robot, now_us, ctx);

	if (rc == FW_PHASE_DONE) {
		ctx->next = PH_WAIT_END;
		return FW_PHASE_NEXT;
	}
	return rc;
}

/* The own sample, after the values phase: into the store (explore's share adds its position
 * to the explore store and broadcasts it with the values put where the band peaks were). */
static int32_t share_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_rover *r = rover(robot);
	struct fw_explore *e = &r->explore;
	const bool valued = e->peak_mant[0] != INSPECT_NO_VALUE;
	int16_t x = (int16_t)(e->motion.pose.x_um / 1000);
	int16_t y = (int16_t)(e->motion.pose.y_um / 1000);

	if (mode_samples_add(&r->samples, x, y, e->peak_exp, valued ? e->peak_mant : NULL, NULL) !=
	    FW_OK) {
		r->rep.samples_refused++;
	}
	return explore_entry(robot, now_us);
}

/* ---- phase: wait for the record's instant ---------------------------------------------------- */

static int32_t slot_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_rover *r = rover(robot);
	const struct fw_config *cfg = &robot->cfg;
	const uint64_t now_swarm = swarm_of(robot, now_us);
	uint64_t at_swarm;

	if (cfg->inspect.estimator == FW_ESTIMATOR_REFERENCE) {
		r->slot = slot_at_or_after(cfg, now_swarm + 1000u);
		at_swarm = slot_start_us(cfg, r->slot);
	} else {
		at_swarm = (now_swarm / INSPECT_FDD_GRID_US + 1u) * INSPECT_FDD_GRID_US;
		r->slot = 0u;
	}
	r->give_up_us = local_of(robot, at_swarm); /* the record's start, local */
	if (at_swarm + record_us(cfg) > explore_end_swarm_us(cfg)) {
		r->give_up_us = 0u; /* no time for another sample */
	}
	return FW_OK;
}

static int32_t slot_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_inspect_rover *r = rover(robot);

	if (r->give_up_us == 0u) {
		ctx->next = PH_WAIT_END;
		return FW_PHASE_NEXT;
	}
	if (now_us < r->give_up_us) {
		ctx->wake_us = earliest(ctx->wake_us, r->give_up_us);
		return FW_PHASE_STAY;
	}
	return FW_PHASE_NEXT;
}

/* ---- phase: the sample's mode values ---------------------------------------------------------- */

/* The band bins of the own spectrum moved to its start, band after band (each band's bins lie
 * above where they go: first_bin >= the bins of the bands before it). */
static int32_t compact_bins(struct fw_robot *robot, uint32_t *bytes)
{
	const struct bands_plan *plan = &rover(robot)->explore.proc.bands.plan;
	int16_t *buf = robot->dev.imu.rec.buf;
	uint32_t at = 0u;

	for (uint32_t i = 0; i < plan->count && i < BANDS_MAX; i++) {
		if (plan->first_bin[i] < at) {
			return FW_ERR_STATE;
		}
		memmove(&buf[2u * at], &buf[2u * plan->first_bin[i]], 4u * plan->bin_count[i]);
		at += plan->bin_count[i];
	}
	*bytes = 4u * at;
	return FW_OK;
}

static int32_t values_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_rover *r = rover(robot);
	const struct mpu6050_record *rec = &robot->dev.imu.rec;
	void *p = NULL;

	r->values_stage = 0u;
	r->ref_ready = 0u;
	r->first_swarm_us = swarm_of(robot, rec->first_sample_us);
	r->give_up_us = now_us + VALUES_WAIT_US +
			(robot->cfg.inspect.estimator == FW_ESTIMATOR_FDD
				 ? (uint64_t)robot->cfg.inspect.share_ms * 1000u : 0u);
	int32_t rc = compact_bins(robot, &r->bins_bytes);
	work_charge(&robot->cpu.work, COPY_FIXED_CYCLES + COPY_CYCLES_PER_BYTE * r->bins_bytes);
	/* the arena again, from its start: the compacted bins are its first block */
	if (rc == FW_OK) {
		rc = arena_reset(&robot->arena);
	}
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, r->bins_bytes, 4u, &p);
	}
	if (rc == FW_OK && p != (void *)rec->buf) {
		rc = FW_ERR_STATE;
	}
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, (uint32_t)sizeof(struct modal_job), 8u, &p);
		r->modal = (struct modal_job *)p;
	}
	return rc;
}

/* The values as the sample carries them: mantissas and one exponent (explore's band peaks'
 * fields, which its share phase broadcasts); no value: INSPECT_NO_VALUE. */
static void values_set(struct fw_robot *robot, const struct modal_values *v, bool ok)
{
	struct fw_explore *e = &rover(robot)->explore;
	struct fw_inspect_rover *r = rover(robot);
	int8_t exp = 0;

	if (ok && modal_values_to_mantissas(v, &exp, e->peak_mant) == FW_OK) {
		e->peak_exp = exp;
		r->rep.samples_valued++;
		return;
	}
	for (uint32_t i = 0; i < BANDS_MAX; i++) {
		e->peak_mant[i] = INSPECT_NO_VALUE;
	}
	e->peak_exp = 0;
	r->rep.samples_unvalued++;
}

static int32_t values_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_inspect_rover *r = rover(robot);
	struct modal_values v;

	if (r->ref_ready == 0u) {
		if (now_us >= r->give_up_us) {
			(void)hal_logf(&robot->hal, HAL_LOG_WARNING,
				       "robot %u: no reference record for sample %u, shared without values",
				       robot->cfg.robot_id, r->explore.sample_seq);
			values_set(robot, NULL, false);
			return FW_PHASE_NEXT;
		}
		ctx->wake_us = earliest(ctx->wake_us, r->give_up_us);
		return FW_PHASE_STAY; /* a message wakes the robot */
	}
	int32_t rc = modal_job_step(r->modal, ctx->work);
	if (rc == FW_ERR_BUSY) {
		ctx->wake_us = now_us;
		return FW_PHASE_STAY;
	}
	if (rc == FW_OK) {
		rc = modal_job_finish(r->modal, &v);
	}
	r->rep.last_values_status = rc;
	if (rc == FW_OK) {
		r->rep.last_imag_ppm = ppm_of(v.imag[0], v.value[0]);
	}
	values_set(robot, &v, rc == FW_OK);
	(void)arena_reset(&robot->arena);
	return FW_PHASE_NEXT;
}

/* ---- phases: the end of the exploration, the estimation ------------------------------------- */

static int32_t wait_end_entry(struct fw_robot *robot, uint64_t now_us)
{
	(void)now_us;
	rover(robot)->explore.rep.done = 1u;
	return FW_OK;
}

static int32_t wait_end_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	const uint64_t end_local = local_of(robot, explore_end_swarm_us(&robot->cfg));

	if (now_us < end_local) {
		ctx->wake_us = earliest(ctx->wake_us, end_local);
		return FW_PHASE_STAY;
	}
	return FW_PHASE_NEXT;
}

void fw_inspect_damage_config(const struct fw_config *cfg, struct damage_config *out)
{
	const struct fw_inspect_config *c = &cfg->inspect;

	*out = (struct damage_config){.modes = cfg->bands.count, .combine = c->combine,
				      .theta_z = c->theta_z, .tile_cells = c->tile_cells,
				      .tile_reach_um = (uint32_t)c->tile_reach_mm * 1000u,
				      .tile_points = c->tile_points};
	for (uint32_t m = 0; m < cfg->bands.count && m < BANDS_MAX; m++) {
		const float sigma_v = c->kernels[3u * m];
		const float length = c->kernels[3u * m + 1u] * c->length_factor;
		const float ratio = sigma_v > 0.0f ? c->kernels[3u * m + 2u] / sigma_v : 0.0f;
		const float l_um = length * 1e6f;
		out->length_um[m] = l_um > 0.0f && l_um < 4e9f ? (uint32_t)(l_um + 0.5f) : 0u;
		out->noise_ratio[m] = ratio > c->noise_floor ? ratio : c->noise_floor;
	}
}

/* What the estimation takes of the arena at most: its first blocks (the table, the flags, the
 * scratch, the job) and then the larger of a tile's selection keys and its GP. */
struct est_arena {
	struct prior_table table;
	struct prior_table_check_job check;
};

static uint32_t round8(uint32_t n)
{
	return (n + 7u) & ~7u;
}

uint32_t fw_inspect_arena_bytes(const struct fw_config *cfg, uint32_t cells)
{
	struct damage_config dc;
	uint32_t gp = 0u;

	fw_inspect_damage_config(cfg, &dc);
	for (uint32_t m = 0; m < dc.modes && m < BANDS_MAX; m++) {
		const uint32_t b = tgp_arena_bytes(dc.tile_points, dc.noise_ratio[m]);
		gp = b > gp ? b : gp;
	}
	const uint32_t keys = 16u * dc.tile_points;
	return round8((uint32_t)sizeof(struct est_arena)) + round8((cells + 7u) / 8u) +
	       round8(dc.tile_cells * dc.tile_cells * 4u) + round8(dc.tile_points * 2u) +
	       round8((uint32_t)sizeof(struct damage_job)) + (keys > gp ? keys : gp) + 16u;
}

enum est_stage {
	EST_CHECK = 0, /* the calibration table's CRC */
	EST_MAP = 1,   /* the damage job */
	EST_DONE = 2,
};

static int32_t estimate_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_rover *r = rover(robot);
	uint8_t header[PRIOR_TABLE_HEADER_BYTES];
	void *p = NULL;

	r->estimating = 1u;
	r->rep.est_start_us = now_us;
	r->est_stage = EST_CHECK;
	r->rep.samples_held = r->samples.count;
	int32_t rc = arena_reset(&robot->arena);
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, (uint32_t)sizeof(struct est_arena), 8u, &p);
	}
	struct est_arena *ea = (struct est_arena *)p;
	if (rc == FW_OK) {
		rc = hal_nvm_read(&robot->hal, 0u, header, sizeof(header));
	}
	if (rc == FW_OK) {
		rc = prior_table_open(&ea->table, header, sizeof(header));
	}
	if (rc == FW_OK) {
		rc = prior_table_check_modes(&ea->table, robot->cfg.bands.count, robot->cfg.bands.centre_mhz,
					     robot->cfg.bands.width_mhz);
	}
	if (rc == FW_OK) {
		rc = prior_table_check_job_begin(&ea->check, &ea->table, &robot->hal);
	}
	r->est = p; /* the arena's first block: the table and its check */
	if (rc != FW_OK) {
		(void)hal_logf(&robot->hal, HAL_LOG_ERROR, "robot %u: no calibration table (%d)",
			       robot->cfg.robot_id, rc);
	}
	return rc;
}

static int32_t map_begin(struct fw_robot *robot)
{
	struct fw_inspect_rover *r = rover(robot);
	struct est_arena *ea = (struct est_arena *)r->est;
	struct damage_config dc;
	void *flags = NULL;
	void *d_tile = NULL;
	void *train = NULL;
	void *job = NULL;

	fw_inspect_damage_config(&robot->cfg, &dc);
	const uint32_t cells = ea->table.cells_x * ea->table.cells_y;
	const uint32_t flags_bytes = (cells + 7u) / 8u;
	int32_t rc = arena_alloc(&robot->arena, flags_bytes, 4u, &flags);
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, dc.tile_cells * dc.tile_cells * (uint32_t)sizeof(float),
				 4u, &d_tile);
	}
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, dc.tile_points * (uint32_t)sizeof(uint16_t), 4u, &train);
	}
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, (uint32_t)sizeof(struct damage_job), 8u, &job);
	}
	if (rc != FW_OK) {
		return rc;
	}
	r->flags = (uint8_t *)flags;
	r->damage = (struct damage_job *)job;
	r->rep.cells = cells;
	rc = damage_job_begin(r->damage, &dc, &r->samples, &ea->table, &robot->hal, &robot->arena,
			      r->flags, flags_bytes, (float *)d_tile, (uint16_t *)train);
	if (rc == FW_OK && r->d_out != NULL) {
		rc = damage_job_d_out(r->damage, r->d_out, r->d_out_count);
	}
	return rc;
}

static void stats_report(struct fw_inspect_rover *r)
{
	r->rep.samples_used = r->stats.samples;
	r->rep.tiles = r->stats.tiles;
	r->rep.points_min = r->stats.points_min;
	r->rep.points_max = r->stats.points_max;
	r->rep.cells_flagged = r->stats.cells_flagged;
	r->rep.mean_d = r->stats.mean_d;
	r->rep.std_d = r->stats.std_d;
	r->rep.threshold = r->stats.threshold;
	r->rep.max_d = r->stats.max_d;
	r->rep.passes_done = r->stats.passes_done;
}

static int32_t estimate_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_inspect_rover *r = rover(robot);
	struct est_arena *ea = (struct est_arena *)r->est;
	int32_t rc;

	if (r->est_stage == EST_CHECK) {
		rc = prior_table_check_job_step(&ea->check, ctx->work);
		if (rc == FW_OK) {
			rc = map_begin(robot);
			r->est_stage = EST_MAP;
			if (rc == FW_OK) {
				rc = FW_ERR_BUSY;
			}
		}
	} else {
		rc = damage_job_step(r->damage, ctx->work);
		(void)damage_job_finish(r->damage, &r->stats);
		stats_report(r);
	}
	if (rc == FW_ERR_BUSY) {
		ctx->wake_us = now_us;
		return FW_PHASE_STAY;
	}
	r->est_status = rc;
	r->rep.est_status = rc;
	r->rep.est_end_us = now_us;
	r->est_stage = EST_DONE;
	if (rc == FW_ERR_NOT_FOUND) {
		(void)hal_logf(&robot->hal, HAL_LOG_WARNING,
			       "robot %u: too few samples with values (%u) for a map", robot->cfg.robot_id,
			       r->stats.samples);
		return FW_PHASE_DONE;
	}
	if (rc != FW_OK) {
		return rc;
	}
	(void)hal_logf(&robot->hal, HAL_LOG_INFO,
		       "robot %u: damage map of %u samples, %u tiles: %u of %u cells flagged "
		       "(D mean %d, std %d, threshold %d, ppm of max)",
		       robot->cfg.robot_id, r->stats.samples, r->stats.tiles, r->stats.cells_flagged,
		       r->stats.cells, ppm_of(r->stats.mean_d, r->stats.max_d),
		       ppm_of(r->stats.std_d, r->stats.max_d), ppm_of(r->stats.threshold, r->stats.max_d));
	return FW_PHASE_NEXT;
}

/* ---- phase: the map to the base station ----------------------------------------------------- */

/* The rovers end their estimations together: each sends its map in its own slot (by id), and
 * a map the base station did not acknowledge goes again, MAP_TRIES times at most. */
#define MAP_SLOT_US 400000u
#define MAP_TRIES 3u

static int32_t report_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_rover *r = rover(robot);
	struct est_arena *ea = (struct est_arena *)r->est;
	const uint32_t cells = ea->table.cells_x * ea->table.cells_y;
	void *p = NULL;

	r->map_sending = 0u;
	r->map_tries = 0u;
	r->give_up_us = now_us + (uint64_t)robot->cfg.robot_id * MAP_SLOT_US;
	if (cells > MSG_MAP_MAX_CELLS || (robot->dev.failed & (1u << FW_DEVICE_RADIO)) != 0u) {
		r->map_tries = MAP_TRIES; /* the map stays on board (the log has its figures) */
		return FW_OK;
	}
	r->map_bytes = (uint16_t)(MSG_MAP_PREFIX_BYTES + (cells + 7u) / 8u);
	int32_t rc = arena_alloc(&robot->arena, r->map_bytes, 4u, &p);
	r->packed = (uint8_t *)p;
	return rc;
}

static int32_t map_send(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_rover *r = rover(robot);
	struct est_arena *ea = (struct est_arena *)r->est;
	const uint32_t cells = ea->table.cells_x * ea->table.cells_y;
	const struct msg m = {.type = MSG_TYPE_DETECTION_MAP,
			      .u.detection_map = {.cells_x = (uint16_t)ea->table.cells_x,
						  .cells_y = (uint16_t)ea->table.cells_y,
						  .first_cell = 0u, .cell_count = (uint16_t)cells,
						  .encoding = MSG_MAP_BITMAP, .data = r->flags,
						  .data_len = (uint16_t)((cells + 7u) / 8u)}};

	(void)now_us;
	r->map_tries++;
	work_charge(&robot->cpu.work, COPY_FIXED_CYCLES + COPY_CYCLES_PER_BYTE * r->map_bytes);
	int32_t rc = fw_comms_send(robot, FW_BASE_STATION_ID, &m, r->packed, r->map_bytes, &r->map_id);
	r->map_sending = rc == FW_OK ? 1u : 0u;
	return rc;
}

static int32_t report_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_inspect_rover *r = rover(robot);
	uint32_t state = LINK_MSG_FREE;

	if (r->map_sending != 0u) {
		if (link_message_state(&robot->comms.link, r->map_id, &state) == FW_OK &&
		    (state == LINK_MSG_QUEUED || state == LINK_MSG_SENDING || state == LINK_MSG_REPAIR_WAIT)) {
			ctx->wake_us = earliest(ctx->wake_us, now_us + 50000u);
			return FW_PHASE_STAY;
		}
		r->map_sending = 0u;
		if (state == LINK_MSG_DONE) {
			r->rep.map_sent = 1u;
			return FW_PHASE_DONE;
		}
		/* not acknowledged: again, a swarm's round of slots later */
		r->give_up_us = now_us + (uint64_t)robot->cfg.swarm_size * MAP_SLOT_US;
	}
	if (r->map_tries >= MAP_TRIES) {
		if (r->rep.map_sent == 0u && r->packed != NULL) {
			(void)hal_logf(&robot->hal, HAL_LOG_WARNING,
				       "robot %u: the base station did not acknowledge the map", robot->cfg.robot_id);
		}
		return FW_PHASE_DONE;
	}
	if (now_us < r->give_up_us) {
		ctx->wake_us = earliest(ctx->wake_us, r->give_up_us);
		return FW_PHASE_STAY;
	}
	if (map_send(robot, now_us) != FW_OK) {
		r->give_up_us = now_us + MAP_SLOT_US;
	}
	ctx->wake_us = earliest(ctx->wake_us, now_us + 50000u);
	return FW_PHASE_STAY;
}

/* ---- the reference robot ------------------------------------------------------------------- */

static int32_t ref_sync_entry(struct fw_robot *robot, uint64_t now_us)
{
	ref(robot)->sync_until_us = now_us + SYNC_WINDOW_US;
	return FW_OK;
}

static int32_t ref_sync_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	if (clock_synced(robot) || now_us >= ref(robot)->sync_until_us) {
		return FW_PHASE_NEXT;
	}
	ctx->wake_us = earliest(ctx->wake_us, earliest(now_us + 100000u, ref(robot)->sync_until_us));
	return FW_PHASE_STAY;
}

static bool ref_sharing(const struct fw_robot *robot)
{
	const struct fw_inspect_reference *f = &robot->m.inspect.u.ref;
	uint32_t state = LINK_MSG_FREE;

	if (f->sharing == 0u || link_message_state(&robot->comms.link, f->share_id, &state) != FW_OK) {
		return false;
	}
	return state == LINK_MSG_QUEUED || state == LINK_MSG_SENDING || state == LINK_MSG_REPAIR_WAIT;
}

/* fdd: the one record again, every share_ms (while the exploration goes on). */
static void ref_rebroadcast(struct fw_robot *robot, uint64_t now_us, uint64_t *wake_us)
{
	struct fw_inspect_reference *f = ref(robot);

	if (robot->cfg.inspect.estimator != FW_ESTIMATOR_FDD || f->have_record == 0u) {
		return;
	}
	if (now_us >= f->next_share_us && !ref_sharing(robot)) {
		if (link_send(&robot->comms.link, LINK_DEST_BROADCAST, f->packed, f->packed_len, now_us,
			      &f->share_id) == FW_OK) {
			f->sharing = 1u;
			f->broadcasts++;
		}
		f->next_share_us = now_us + (uint64_t)robot->cfg.inspect.share_ms * 1000u;
	}
	*wake_us = earliest(*wake_us, f->next_share_us);
}

static int32_t ref_wait_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_reference *f = ref(robot);
	const struct fw_config *cfg = &robot->cfg;

	f->slot = cfg->inspect.estimator == FW_ESTIMATOR_FDD
		      ? 0u : slot_at_or_after(cfg, swarm_of(robot, now_us) + 1000u);
	f->start_swarm_us = slot_start_us(cfg, f->slot);
	return FW_OK;
}

static int32_t ref_wait_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_inspect_reference *f = ref(robot);
	const struct fw_config *cfg = &robot->cfg;

	ref_rebroadcast(robot, now_us, &ctx->wake_us);
	if (swarm_of(robot, now_us) >= explore_end_swarm_us(cfg)) {
		return ref_sharing(robot) ? FW_PHASE_STAY : FW_PHASE_DONE;
	}
	if (cfg->inspect.estimator == FW_ESTIMATOR_FDD && f->have_record != 0u) {
		ctx->wake_us = earliest(ctx->wake_us, local_of(robot, explore_end_swarm_us(cfg)));
		return FW_PHASE_STAY; /* its one record is taken: it only re-broadcasts */
	}
	const uint64_t at = local_of(robot, f->start_swarm_us);
	if (now_us < at) {
		ctx->wake_us = earliest(ctx->wake_us, at);
		return FW_PHASE_STAY;
	}
	return FW_PHASE_NEXT;
}

static int32_t ref_record_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_reference *f = ref(robot);

	return fw_sampling_record_begin(robot, &f->record, &f->drain_us, now_us);
}

static int32_t ref_record_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	int32_t rc = fw_sampling_record_poll(robot, &ref(robot)->drain_us, now_us, ctx->irq_bits,
					     &ctx->wake_us);

	return rc == FW_ERR_BUSY ? FW_PHASE_STAY : (rc == FW_OK ? FW_PHASE_NEXT : rc);
}

static int32_t ref_process_entry(struct fw_robot *robot, uint64_t now_us)
{
	struct fw_inspect_reference *f = ref(robot);

	f->first_swarm_us = swarm_of(robot, robot->dev.imu.rec.first_sample_us);
	return fw_sampling_process_begin(robot, &f->proc, &f->stage, &f->record, now_us);
}

static int32_t ref_process_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_inspect_reference *f = ref(robot);
	int32_t exp = 0;
	int32_t rc;

	ref_rebroadcast(robot, now_us, &ctx->wake_us);
	rc = fw_sampling_process_step(robot, &f->proc, &f->stage, &f->record, &f->bands, &exp, ctx->work);
	if (rc == FW_ERR_BUSY) {
		ctx->wake_us = now_us;
		return FW_PHASE_STAY;
	}
	return rc == FW_OK ? FW_PHASE_NEXT : rc;
}

/* The slot's record goes out REF_SHARE_MARGIN_US after the slot's record ended, once the
 * previous one is out of the outbox. */
static int32_t ref_share_step(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx)
{
	struct fw_inspect_reference *f = ref(robot);
	const uint64_t at = local_of(robot, f->start_swarm_us + record_us(&robot->cfg) + REF_SHARE_MARGIN_US);
	uint32_t bands_len = 0u;
	uint16_t len = 0u;

	if (now_us < at || ref_sharing(robot)) {
		ctx->wake_us = earliest(ctx->wake_us, ref_sharing(robot) ? now_us + 50000u : at);
		return FW_PHASE_STAY;
	}
	int32_t rc = bands_record_pack(&f->bands, &f->packed[MSG_BAND_RECORD_PREFIX_BYTES],
				       BANDS_PACKED_MAX_BYTES, &bands_len);
	struct msg m = {.type = MSG_TYPE_BAND_RECORD,
			.u.band_record = {.start_us = f->first_swarm_us, .x_mm = 0, .y_mm = 0,
					  .record_seq = (uint16_t)f->slot,
					  .bands = &f->packed[MSG_BAND_RECORD_PREFIX_BYTES],
					  .bands_len = (uint16_t)bands_len}};
	if (rc == FW_OK) {
		rc = msg_pack(&m, f->packed, sizeof(f->packed), &len);
	}
	if (rc != FW_OK) {
		return rc;
	}
	f->packed_len = len;
	f->have_record = 1u;
	f->records++;
	if ((robot->dev.failed & (1u << FW_DEVICE_RADIO)) == 0u &&
	    link_send(&robot->comms.link, LINK_DEST_BROADCAST, f->packed, len, now_us, &f->share_id) ==
		    FW_OK) {
		f->sharing = 1u;
		f->broadcasts++;
	}
	f->next_share_us = now_us + (uint64_t)robot->cfg.inspect.share_ms * 1000u;
	ctx->next = PH_REF_WAIT;
	return FW_PHASE_NEXT;
}

/* ---- the table -------------------------------------------------------------------------------- */

#define NEEDS_IMU FW_NEEDS(FW_DEVICE_IMU)
#define NEEDS_RADIO FW_NEEDS(FW_DEVICE_RADIO)

static const struct fw_phase inspect_phases[PH_COUNT] = {
	[PH_IMU_BOOT] = {.name = "imu_boot", .needs = NEEDS_IMU, .next = PH_SYNC,
			 .entry = boot_entry, .step = boot_step},
	[PH_SYNC] = {.name = "sync", .needs = NEEDS_RADIO, .next = PH_SETTLE, .entry = explore_entry,
		     .step = explore_step},
	[PH_SETTLE] = {.name = "settle", .needs = NEEDS_IMU, .next = PH_SLOT, .entry = explore_entry,
		       .step = explore_step},
	[PH_RECORD] = {.name = "record", .needs = NEEDS_IMU, .next = PH_PROCESS, .entry = explore_entry,
		       .step = explore_step},
	[PH_PROCESS] = {.name = "process", .needs = 0u, .next = PH_VALUES, .entry = explore_entry,
			.step = explore_step},
	[PH_SHARE] = {.name = "share", .needs = 0u, .next = PH_SELECT, .entry = share_entry,
		      .step = explore_step},
	[PH_SELECT] = {.name = "select", .needs = 0u, .next = PH_AIM, .entry = explore_entry,
		       .step = select_step},
	[PH_AIM] = {.name = "aim", .needs = NEEDS_IMU, .next = PH_DRIVE, .ranging = true,
		    .entry = explore_entry, .step = explore_step},
	[PH_DRIVE] = {.name = "drive", .needs = NEEDS_IMU, .next = PH_LOCATE, .ranging = true,
		      .entry = explore_entry, .step = explore_step},
	[PH_AVOID_TURN] = {.name = "avoid_turn", .needs = NEEDS_IMU, .next = PH_AVOID_DRIVE,
			   .ranging = true, .entry = explore_entry, .step = explore_step},
	[PH_AVOID_DRIVE] = {.name = "avoid_drive", .needs = NEEDS_IMU, .next = PH_AIM, .ranging = true,
			    .entry = explore_entry, .step = explore_step},
	[PH_BACKOFF] = {.name = "backoff", .needs = NEEDS_IMU, .next = PH_LOCATE, .ranging = true,
			.entry = explore_entry, .step = explore_step},
	[PH_LOCATE] = {.name = "locate", .needs = 0u, .next = PH_SETTLE, .ranging = true,
		       .entry = explore_entry, .step = locate_step},
	[PH_SLOT] = {.name = "slot", .needs = 0u, .next = PH_RECORD, .entry = slot_entry,
		     .step = slot_step},
	[PH_VALUES] = {.name = "values", .needs = 0u, .next = PH_SHARE, .entry = values_entry,
		       .step = values_step},
	[PH_WAIT_END] = {.name = "wait_end", .needs = 0u, .next = PH_ESTIMATE, .entry = wait_end_entry,
			 .step = wait_end_step},
	[PH_ESTIMATE] = {.name = "estimate", .needs = 0u, .next = PH_REPORT, .entry = estimate_entry,
			 .step = estimate_step},
	[PH_REPORT] = {.name = "report", .needs = 0u, .next = PH_REPORT, .entry = report_entry,
		       .step = report_step},
	[PH_REF_SYNC] = {.name = "ref_sync", .needs = 0u, .next = PH_REF_WAIT, .entry = ref_sync_entry,
			 .step = ref_sync_step},
	[PH_REF_WAIT] = {.name = "ref_wait", .needs = 0u, .next = PH_REF_RECORD,
			 .entry = ref_wait_entry, .step = ref_wait_step},
	[PH_REF_RECORD] = {.name = "ref_record", .needs = NEEDS_IMU, .next = PH_REF_PROCESS,
			   .entry = ref_record_entry, .step = ref_record_step},
	[PH_REF_PROCESS] = {.name = "ref_process", .needs = 0u, .next = PH_REF_SHARE,
			    .entry = ref_process_entry, .step = ref_process_step},
	[PH_REF_SHARE] = {.name = "ref_share", .needs = 0u, .next = PH_REF_WAIT, .entry = NULL,
			  .step = ref_share_step},
};

const struct fw_mission fw_mission_inspect = {
	.name = "inspect",
	.phases = inspect_phases,
	.phase_count = PH_COUNT,
	.init = inspect_init,
	.on_message = inspect_on_message,
};

/* ---- debug probes ----------------------------------------------------------------------------- */

int32_t fw_inspect_report_get(const struct fw_robot *robot, struct fw_inspect_report *report)
{
	if (robot == NULL || robot->magic != FW_ROBOT_MAGIC || report == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (robot->cfg.mission != FW_MISSION_INSPECT) {
		return FW_ERR_STATE;
	}
	if (is_reference(robot)) {
		const struct fw_inspect_reference *f = &robot->m.inspect.u.ref;
		*report = (struct fw_inspect_report){.reference = 1u, .reference_records = f->records,
						     .reference_broadcasts = f->broadcasts,
						     .est_status = FW_ERR_NOT_SUPPORTED};
		return FW_OK;
	}
	*report = robot->m.inspect.u.rover.rep;
	report->samples_held = robot->m.inspect.u.rover.samples.count;
	report->samples_dropped = robot->m.inspect.u.rover.samples.dropped;
	return FW_OK;
}

int32_t fw_inspect_debug_d_out(struct fw_robot *robot, float *d, uint32_t count)
{
	if (robot == NULL || robot->magic != FW_ROBOT_MAGIC || (d == NULL && count != 0u)) {
		return FW_ERR_INVALID_ARG;
	}
	if (robot->cfg.mission != FW_MISSION_INSPECT || is_reference(robot)) {
		return FW_ERR_STATE;
	}
	robot->m.inspect.u.rover.d_out = d;
	robot->m.inspect.u.rover.d_out_count = count;
	return FW_OK;
}

int32_t fw_inspect_flags_get(const struct fw_robot *robot, uint8_t *flags, uint32_t bytes)
{
	if (robot == NULL || robot->magic != FW_ROBOT_MAGIC || flags == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (robot->cfg.mission != FW_MISSION_INSPECT || is_reference(robot)) {
		return FW_ERR_STATE;
	}
	const struct fw_inspect_rover *r = &robot->m.inspect.u.rover;
	if (r->est_status != FW_OK || r->flags == NULL) {
		return FW_ERR_STATE;
	}
	const uint32_t need = (r->rep.cells + 7u) / 8u;
	if (bytes < need) {
		return FW_ERR_INVALID_ARG;
	}
	memcpy(flags, r->flags, need);
	return FW_OK;
}
