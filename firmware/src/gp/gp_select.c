/*
 * GP target selection (see gp_select_target_f32 in swarmfw/gp.h).
 *
 * Everything after the input conversion is integer: positions are Q24 length scales relative
 * to x_k, candidates come from trig_sincos_q30 (swarmfw/trig.h), distances are
 * compared squared in Q48, variances in Q60. The eligibility test (theta_x) runs first, so a
 * candidate too close to a sample costs no solve.
 */
#include "swarmfw/gp.h"

#include <stddef.h>

#include "gp_internal.h"
#include "swarmfw/cost_model.h"
#include "swarmfw/status.h"
#include "swarmfw/trig.h"

static int32_t mul_q30(int32_t a, int32_t b)
{
	return (int32_t)((gp_mul_s64(a, b) + (1 << 29)) >> 30);
}

/*
 * Tie band of the argmax: variances within 2^-GP_TIE_LOG2 (relative) of the largest count as
 * equal, and the first of them in candidate order wins. Symmetric configurations (a single
 * sample at x_k: every candidate of a ring has the same variance) then give the same target
 * whatever the last bits of the arithmetic, as in exact arithmetic.
 */
static int64_t tie_band(int64_t v)
{
	return (v > 0) ? (v >> GP_TIE_LOG2) : 0;
}

static int32_t check_config(const struct gp_select_config *cfg, float xk, float yk)
{
	int32_t st = gp_kernel_check(&cfg->kernel);
	if (st != FW_OK) {
		return st;
	}
	if (!gp_isfinite(cfg->r_t_m) || !gp_isfinite(cfg->r_e_m) || !gp_isfinite(cfg->theta_var) ||
	    !gp_isfinite(cfg->theta_x_m) || !gp_isfinite(xk) || !gp_isfinite(yk)) {
		return FW_ERR_NUMERIC;
	}
	if (cfg->steps == 0 || cfg->steps > GP_MAX_STEPS || !(cfg->r_t_m > 0.0f) ||
	    !(cfg->r_e_m > 0.0f) || !(cfg->theta_x_m >= 0.0f)) {
		return FW_ERR_INVALID_ARG;
	}
	return FW_OK;
}

/* Phases of a selection (0: not begun). */
enum {
	SELECT_IDLE = 0,
	SELECT_NEAR,        /* the samples within reach of x_k, by samples */
	SELECT_SETUP,       /* constants, the arrays, the spokes */
	SELECT_TRAIN,       /* an attempt's training set, by near samples */
	SELECT_FACTOR,      /* its factorization */
	SELECT_CANDIDATE,   /* the next candidate: placement, theta_x */
	SELECT_ROWS,        /* its bounded solve */
	SELECT_ATTEMPT_END, /* pass 2: the argmax; the next attempt or the end */
	SELECT_DONE
};

int32_t gp_select_job_begin(struct gp_select_job *job, const struct gp_select_config *cfg,
			    struct arena *a, float xk_m, float yk_m, const float *samples_xy_m,
			    uint32_t n_samples)
{
	void *p = 0;

	if (job == 0) {
		return FW_ERR_INVALID_ARG;
	}
	job->phase = SELECT_IDLE;
	if (cfg == 0 || a == 0 || (samples_xy_m == 0 && n_samples != 0)) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t st = check_config(cfg, xk_m, yk_m);
	if (st != FW_OK) {
		return st;
	}
	/* the rest of the constants (gp_kernel_derive) are the setup's; this is the same 2^24 / l */
	const float q24_per_m = 16777216.0f / cfg->kernel.length_m;

	/* Reach, in Q24: a sample farther than this (in x or y) from x_k can neither train a GP
	 * of either attempt nor be within theta_x of a candidate. */
	const float r_e = (float)GP_SELECT_ATTEMPTS * cfg->r_e_m * q24_per_m;
	const float r_c = (float)GP_SELECT_ATTEMPTS * cfg->r_t_m * q24_per_m;
	const float th = cfg->theta_x_m * q24_per_m;
	const float reach = (r_e > r_c + th) ? r_e : r_c + th;
	const float max_reach = (float)(GP_MAX_RANGE_LENGTHS / 2) * 16777216.0f;
	if (!(reach < max_reach) || !(th < max_reach)) {
		return FW_ERR_INVALID_ARG;
	}
	arena_mark(a, &job->mark);
	st = arena_alloc(a, GP_MAX_NEAR_POINTS * 2 * 4, 4, &p);
	if (st != FW_OK) {
		return st;
	}
	job->cfg = *cfg;
	job->fx.q24_per_m = q24_per_m;
	job->arena = a;
	job->samples_xy_m = samples_xy_m;
	job->n_samples = n_samples;
	job->xk_m = xk_m;
	job->yk_m = yk_m;
	job->reach = reach;
	job->theta_q24 = (int32_t)th;
	job->theta2 = (uint64_t)gp_mul_s64(job->theta_q24, job->theta_q24);
	job->near = (int32_t *)p;
	job->n_near = 0;
	job->phase = SELECT_NEAR;
	job->pos = 0;
	job->status = FW_ERR_BUSY;
	job->region_on = 0;
	return FW_OK;
}

/* A bound in Q24 relative to x_k, clamped well inside int32 (beyond the reach it cuts nothing). */
static int32_t region_bound(float bound_m, float xk_m, float q24_per_m)
{
	const float limit = (float)GP_MAX_RANGE_LENGTHS * 16777216.0f;
	const float v = (bound_m - xk_m) * q24_per_m;
	return (int32_t)(v > limit ? limit : (v < -limit ? -limit : v));
}

int32_t gp_select_job_region(struct gp_select_job *job, float x_min_m, float y_min_m,
			     float x_max_m, float y_max_m)
{
	if (job == 0 || job->phase != SELECT_NEAR || job->pos != 0) {
		return FW_ERR_INVALID_ARG;
	}
	if (!gp_isfinite(x_min_m) || !gp_isfinite(y_min_m) || !gp_isfinite(x_max_m) ||
	    !gp_isfinite(y_max_m)) {
		return FW_ERR_NUMERIC;
	}
	if (!(x_min_m <= x_max_m) || !(y_min_m <= y_max_m)) {
		return FW_ERR_INVALID_ARG;
	}
	const float q = job->fx.q24_per_m;
	job->region_q24[0] = region_bound(x_min_m, job->xk_m, q);
	job->region_q24[1] = region_bound(y_min_m, job->yk_m, q);
	job->region_q24[2] = region_bound(x_max_m, job->xk_m, q);
	job->region_q24[3] = region_bound(y_max_m, job->yk_m, q);
	job->region_on = 1;
	return FW_OK;
}

/* Samples [pos, pos + count): those within reach join the near list, relative to x_k. */
static int32_t near_scan(struct gp_select_job *job, uint32_t count)
{
	const float q24_per_m = job->fx.q24_per_m;
	const float reach = job->reach;
	for (uint32_t j = job->pos; j < job->pos + count; j++) {
		const float sx = job->samples_xy_m[2 * j];
		const float sy = job->samples_xy_m[2 * j + 1];
		if (!gp_isfinite(sx) || !gp_isfinite(sy)) {
			return FW_ERR_NUMERIC;
		}
		const float dx = (sx - job->xk_m) * q24_per_m;
		const float dy = (sy - job->yk_m) * q24_per_m;
		if (dx < reach && dx > -reach && dy < reach && dy > -reach) {
			if (job->n_near == GP_MAX_NEAR_POINTS) {
				return FW_ERR_NO_MEMORY;
			}
			job->near[2 * job->n_near] = (int32_t)dx;
			job->near[2 * job->n_near + 1] = (int32_t)dy;
			job->n_near++;
		}
	}
	return FW_OK;
}

/* Starts attempt `attempt`: its training radius; the ranking begins. */
static void attempt_begin(struct gp_select_job *job, uint32_t attempt)
{
	/* training set: the nearest GP_MAX_TRAIN samples closer than attempt * r_e */
	const int32_t re_q24 = (int32_t)((float)attempt * job->cfg.r_e_m * job->fx.q24_per_m);
	job->re2 = (uint64_t)gp_mul_s64(re_q24, re_q24);
	job->attempt = attempt;
	job->n_train = 0;
	job->pos = 0;
	job->phase = SELECT_TRAIN;
}

/* The constants, the arrays of the attempts, and the spokes: angle 2 pi n / s_t, n = 1..s_t. */
static int32_t select_setup(struct gp_select_job *job)
{
	struct arena *a = job->arena;
	const uint32_t steps = job->cfg.steps;
	void *p = 0;

	(void)gp_kernel_derive(&job->cfg.kernel, &job->fx); /* checked by begin */
	/* variance threshold: var / c > theta_var / c, in Q60 */
	const float thr_ratio = job->cfg.theta_var / job->fx.c;
	job->thr_q60 = (thr_ratio < 0.0f) ? -1 : gp_f32_to_q60(thr_ratio);

	int32_t st = arena_alloc(a, GP_MAX_TRAIN * sizeof(struct gp_train_slot), 8, &p);
	job->slots = (struct gp_train_slot *)p;
	if (st == FW_OK) {
		st = arena_alloc(a, GP_MAX_TRAIN * 2 * 4, 4, &p);
		job->train_u = (int32_t *)p;
	}
	if (st == FW_OK) {
		st = arena_alloc(a, GP_MAX_CANDIDATES * sizeof(int64_t), 8, &p);
		job->cand_var = (int64_t *)p;
	}
	if (st == FW_OK) {
		st = arena_alloc(a, steps * 2 * 4, 4, &p);
		job->spokes = (int32_t *)p;
	}
	if (st != FW_OK) {
		return st;
	}
	for (uint32_t n = 1; n <= steps; n++) {
		const uint32_t phase = (uint32_t)((((uint64_t)n << 32) + steps / 2) / steps);
		trig_sincos_q30(phase, &job->spokes[2 * (n - 1)], &job->spokes[2 * (n - 1) + 1]);
	}
	arena_mark(a, &job->model_mark);
	attempt_begin(job, 1);
	return FW_OK;
}

/*
 * Near samples [pos, pos + count) into the training slots, sorted by (d2, index), the farthest
 * dropped when full. Returns the slots passed over (and shifted) on the way.
 */
static uint32_t train_rank(struct gp_select_job *job, uint32_t count)
{
	struct gp_train_slot *const slots = job->slots;
	uint32_t n_train = job->n_train;
	uint32_t moved = 0;
	for (uint32_t j = job->pos; j < job->pos + count; j++) {
		const uint64_t d2 = gp_dist2_q48(job->near[2 * j], job->near[2 * j + 1], 0, 0);
		if (d2 >= job->re2) {
			continue;
		}
		/* insertion into slots sorted by (d2, index); drop the farthest when full */
		uint32_t pos = n_train;
		while (pos > 0 && slots[pos - 1].d2 > d2) {
			pos--;
		}
		moved += n_train - pos;
		if (pos >= GP_MAX_TRAIN) {
			continue;
		}
		uint32_t last = (n_train < GP_MAX_TRAIN) ? n_train : GP_MAX_TRAIN - 1;
		for (uint32_t q = last; q > pos; q--) {
			slots[q] = slots[q - 1];
		}
		slots[pos].d2 = d2;
		slots[pos].index = j;
		if (n_train < GP_MAX_TRAIN) {
			n_train++;
		}
	}
	job->n_train = n_train;
	return moved;
}

/* The training set's coordinates, and its factorization begins. */
static int32_t train_done(struct gp_select_job *job)
{
	for (uint32_t q = 0; q < job->n_train; q++) {
		job->train_u[2 * q] = job->near[2 * job->slots[q].index];
		job->train_u[2 * q + 1] = job->near[2 * job->slots[q].index + 1];
	}
	job->phase = SELECT_FACTOR;
	return gp_factor_begin(&job->factor, &job->model, job->arena, &job->fx, job->train_u, 0, 0,
			       job->n_train);
}

/* Candidate position of ring m (1..s_t) in the attempt: radius attempt m r_t / s_t, Q24. */
static int32_t ring_radius(const struct gp_select_job *job, uint32_t m)
{
	return (int32_t)((float)(job->attempt * m) * job->cfg.r_t_m * job->fx.q24_per_m /
			 (float)job->cfg.steps);
}

/*
 * Places candidate job->cand (ring by ring, spoke by spoke) and tests it against theta_x
 * (first, so a candidate too close to a sample costs no solve). An eligible one starts its
 * solve. Returns the samples tested.
 */
static uint32_t candidate_place(struct gp_select_job *job)
{
	const uint32_t steps = job->cfg.steps;
	const uint32_t c = job->cand;
	const int32_t theta = job->theta_q24;
	uint32_t tested = 0;

	if (c % steps == 0) {
		job->ring_r = ring_radius(job, c / steps + 1);
	}
	const int32_t *spoke = &job->spokes[2 * (c % steps)];
	const int32_t cx = mul_q30(job->ring_r, spoke[0]);
	const int32_t cy = mul_q30(job->ring_r, spoke[1]);
	int eligible = 1;
	job->cand_var[c] = INT64_MIN;
	if (job->region_on && (cx < job->region_q24[0] || cy < job->region_q24[1] ||
			       cx > job->region_q24[2] || cy > job->region_q24[3])) {
		eligible = 0; /* off the region: no theta_x test, no solve */
	}
	for (uint32_t j = 0; j < job->n_near && eligible; j++) {
		const int32_t dx = cx - job->near[2 * j];
		const int32_t dy = cy - job->near[2 * j + 1];
		tested++;
		if (dx < theta && dx > -theta && dy < theta && dy > -theta &&
		    gp_dist2_q48(cx, cy, job->near[2 * j], job->near[2 * j + 1]) < job->theta2) {
			eligible = 0;
		}
	}
	if (!eligible) {
		job->cand++;
		return tested;
	}
	job->n_eligible++;
	/* The running variance only decreases: once it is below the tie band of the largest so
	 * far, this candidate can be neither the largest nor the target, and its solve stops
	 * there. */
	job->floor = (job->best_any == INT64_MIN) ? INT64_MIN : job->best_any - tie_band(job->best_any) - 1;
	gp_query_start(&job->model, &job->query, cx, cy);
	job->phase = SELECT_ROWS;
	return tested;
}

/* The candidate's solve is complete (or stopped below the floor, more == 0). */
static void candidate_done(struct gp_select_job *job, int more)
{
	if (more) {
		const int64_t v = job->query.v;
		job->cand_var[job->cand] = v;
		if (v > job->best_any) {
			job->best_any = v;
		}
	}
	job->cand++;
	job->phase = SELECT_CANDIDATE;
}

/*
 * Pass 2 (eq. 5 with a robust argmax): the first candidate, ring by ring and spoke by spoke,
 * above the threshold and within the tie band of the largest variance; then the attempt's
 * report, and the end or the next attempt. Returns the candidates compared.
 */
static uint32_t attempt_end(struct gp_select_job *job)
{
	const uint32_t steps = job->cfg.steps;
	const float c = job->fx.c;
	struct gp_target *out = &job->result;
	uint32_t best = GP_MAX_CANDIDATES;
	uint32_t compared = 0;

	if (job->n_eligible != 0 && job->best_any > job->thr_q60) {
		const int64_t band = job->best_any - tie_band(job->best_any);
		for (uint32_t k = 0; k < steps * steps; k++) {
			compared++;
			if (job->cand_var[k] != INT64_MIN && job->cand_var[k] >= band &&
			    job->cand_var[k] > job->thr_q60) {
				best = k;
				break;
			}
		}
	}
	out->attempt = job->attempt;
	out->n_train = job->n_train;
	out->n_eligible = job->n_eligible;
	out->max_variance = (job->best_any > 0) ? gp_q60_to_f32(job->best_any) * c : 0.0f;
	if (best < GP_MAX_CANDIDATES) {
		const uint32_t m = best / steps + 1;
		const uint32_t n = best % steps + 1;
		const int32_t r = ring_radius(job, m);
		out->ring = m;
		out->spoke = n;
		out->variance = gp_q60_to_f32(job->cand_var[best]) * c;
		out->x_m = job->xk_m + (float)mul_q30(r, job->spokes[2 * (n - 1)]) * job->fx.m_per_q24;
		out->y_m = job->yk_m + (float)mul_q30(r, job->spokes[2 * (n - 1) + 1]) * job->fx.m_per_q24;
		job->status = FW_OK;
	} else if (job->attempt < GP_SELECT_ATTEMPTS) {
		arena_release(job->arena, job->model_mark);
		attempt_begin(job, job->attempt + 1);
		return compared;
	} else {
		out->ring = 0;
		out->spoke = 0;
		out->variance = 0.0f;
		out->x_m = job->xk_m;
		out->y_m = job->yk_m;
		job->status = FW_ERR_NOT_FOUND;
	}
	arena_release(job->arena, job->mark);
	job->phase = SELECT_DONE;
	return compared;
}

static int32_t select_fail(struct gp_select_job *job, int32_t st)
{
	arena_release(job->arena, job->mark);
	job->phase = SELECT_DONE;
	job->status = st;
	return st;
}

int32_t gp_select_job_step(struct gp_select_job *job, struct work_budget *budget)
{
	int32_t st;
	if (job == 0 || budget == 0) {
		return FW_ERR_INVALID_ARG;
	}
	if (job->phase == SELECT_IDLE) {
		return FW_ERR_STATE;
	}
	while (job->phase != SELECT_DONE) {
		uint32_t units;
		uint32_t inner;
		switch (job->phase) {
		case SELECT_NEAR:
			if (job->pos == job->n_samples) {
				job->phase = SELECT_SETUP;
				break;
			}
			units = cost_affordable_units(budget, COST_GP_NEAR, 0, job->n_samples - job->pos);
			if (units == 0) {
				return FW_ERR_BUSY;
			}
			st = near_scan(job, units);
			if (st != FW_OK) {
				return select_fail(job, st);
			}
			job->pos += units;
			cost_charge(budget, COST_GP_NEAR, units, 0);
			break;
		case SELECT_SETUP:
			if (!cost_affords(budget, COST_GP_SPOKES, job->cfg.steps, 0)) {
				return FW_ERR_BUSY;
			}
			st = select_setup(job);
			if (st != FW_OK) {
				return select_fail(job, st);
			}
			cost_charge(budget, COST_GP_SPOKES, job->cfg.steps, 0);
			break;
		case SELECT_TRAIN:
			units = 0;
			inner = 0;
			if (job->pos < job->n_near) {
				units = cost_affordable_units(budget, COST_GP_TRAIN, GP_MAX_TRAIN * 256u,
							      job->n_near - job->pos);
				if (units == 0) {
					return FW_ERR_BUSY;
				}
				inner = train_rank(job, units);
				job->pos += units;
			}
			if (job->pos == job->n_near) {
				st = train_done(job);
				if (st != FW_OK) {
					return select_fail(job, st);
				}
			}
			if (units != 0) {
				cost_charge(budget, COST_GP_TRAIN, units, inner);
			}
			break;
		case SELECT_FACTOR:
			st = gp_factor_step(&job->factor, &job->model, job->arena, budget);
			if (st == FW_ERR_BUSY) {
				return st;
			}
			if (st != FW_OK) {
				return select_fail(job, st);
			}
			job->cand = 0;
			job->best_any = INT64_MIN;
			job->n_eligible = 0;
			job->phase = SELECT_CANDIDATE;
			break;
		case SELECT_CANDIDATE:
			if (job->cand == job->cfg.steps * job->cfg.steps) {
				job->phase = SELECT_ATTEMPT_END;
				break;
			}
			if (!cost_affords(budget, COST_GP_CANDIDATE, 1, job->n_near)) {
				return FW_ERR_BUSY;
			}
			inner = candidate_place(job);
			cost_charge(budget, COST_GP_CANDIDATE, 1, inner);
			break;
		case SELECT_ROWS: {
			const uint32_t n = job->model.n;
			if (job->query.row == n) {
				candidate_done(job, 1); /* no training point: the prior */
				break;
			}
			units = cost_affordable_rows(budget, COST_GP_VAR_ROWS, job->query.row,
						     n - job->query.row);
			if (units == 0) {
				return FW_ERR_BUSY;
			}
			const uint32_t row0 = job->query.row;
			const int more = gp_query_rows(&job->model, &job->query, units, job->floor, &inner);
			if (!more || job->query.row == n) {
				candidate_done(job, more);
			}
			cost_charge(budget, COST_GP_VAR_ROWS, job->query.row - row0, inner);
			break;
		}
		default: /* SELECT_ATTEMPT_END: sized for every candidate compared */
			if (!cost_affords(budget, COST_GP_ATTEMPT_END, job->cfg.steps * job->cfg.steps, 0)) {
				return FW_ERR_BUSY;
			}
			units = attempt_end(job);
			cost_charge(budget, COST_GP_ATTEMPT_END, units, 0);
			break;
		}
	}
	return job->status;
}

int32_t gp_select_job_finish(const struct gp_select_job *job, struct gp_target *out)
{
	if (job == 0 || out == 0) {
		return FW_ERR_INVALID_ARG;
	}
	if (job->phase != SELECT_DONE) {
		return FW_ERR_STATE;
	}
	if (job->status == FW_OK || job->status == FW_ERR_NOT_FOUND) {
		*out = job->result;
	}
	return job->status;
}

int32_t gp_select_target_f32(const struct gp_select_config *cfg, struct arena *a, float xk_m,
			     float yk_m, const float *samples_xy_m, uint32_t n_samples,
			     struct gp_target *out)
{
	struct gp_select_job job;
	struct work_budget budget;

	if (out == 0) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t st = gp_select_job_begin(&job, cfg, a, xk_m, yk_m, samples_xy_m, n_samples);
	if (st != FW_OK) {
		return st;
	}
	do {
		work_budget_init(&budget, UINT32_MAX);
		st = gp_select_job_step(&job, &budget);
	} while (st == FW_ERR_BUSY);
	return gp_select_job_finish(&job, out);
}
