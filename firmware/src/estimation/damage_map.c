/*
 * The on-board damage map (see swarmfw/damage_map.h).
 */
#include "swarmfw/damage_map.h"

#include <stddef.h>

#include "estimation/est_float.h"
#include "swarmfw/cost_model.h"
#include "swarmfw/status.h"

/* Phases of a job (0: not begun). */
enum {
	DJ_IDLE = 0,
	DJ_NORM,      /* sums of squares of the values and the prior, their products */
	DJ_DMAX,      /* the largest |d| of each mode */
	DJ_DSTORE,    /* d into the store */
	DJ_TILE,      /* a tile begins: its rectangle, grid, candidates */
	DJ_SELECT,    /* its training samples */
	DJ_GP,        /* one mode's GP on the tile */
	DJ_CURVATURE, /* that mode's curvature into the tile's D */
	DJ_TILE_END,  /* pass 1: sums of D; pass 2: the flags */
	DJ_THRESHOLD, /* between the passes */
	DJ_NORMS_DONE, /* the norms and signs from the sums */
	DJ_DSCALE_DONE, /* the differences' scales */
	DJ_DONE
};

int32_t damage_config_check(const struct damage_config *cfg, const char **bad_field)
{
	const char *bad = NULL;

	if (cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (cfg->modes == 0u || cfg->modes > BANDS_MAX) {
		bad = "modes";
	} else if (cfg->combine >= DAMAGE_COMBINE_COUNT) {
		bad = "combine";
	} else if (!est_isfinite(cfg->theta_z) || !(cfg->theta_z > 0.0f) || cfg->theta_z > 100.0f) {
		bad = "theta_z";
	} else if (cfg->tile_cells == 0u || cfg->tile_cells > DAMAGE_TILE_CELLS_MAX) {
		bad = "tile_cells";
	} else if (cfg->tile_reach_um > TGP_COORD_MAX_UM / 2u) {
		bad = "tile_reach_um";
	} else if (cfg->tile_points == 0u || cfg->tile_points > TGP_POINTS_MAX) {
		bad = "tile_points";
	}
	for (uint32_t m = 0; bad == NULL && m < cfg->modes; m++) {
		const struct tgp_kernel k = {cfg->length_um[m], cfg->noise_ratio[m]};
		if (k.length_um < TGP_LENGTH_MIN_UM || k.length_um > TGP_LENGTH_MAX_UM) {
			bad = "length_um";
		} else if (tgp_kernel_check(&k) != FW_OK) {
			bad = "noise_ratio";
		}
	}
	if (bad != NULL) {
		if (bad_field != NULL) {
			*bad_field = bad;
		}
		return FW_ERR_CONFIG;
	}
	return FW_OK;
}

int32_t damage_job_begin(struct damage_job *job, const struct damage_config *cfg,
			 struct mode_samples *samples, const struct prior_table *table,
			 const struct hal *hal, struct arena *a, uint8_t *flags, uint32_t flags_bytes,
			 float *d_tile, uint16_t *train)
{
	if (job == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	job->phase = DJ_IDLE;
	if (cfg == NULL || samples == NULL || table == NULL || hal == NULL || a == NULL ||
	    flags == NULL || d_tile == NULL || train == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (damage_config_check(cfg, NULL) != FW_OK) {
		return FW_ERR_CONFIG;
	}
	const uint32_t cells = table->cells_x * table->cells_y;
	if (samples->modes != cfg->modes || table->modes != cfg->modes ||
	    flags_bytes < (cells + 7u) / 8u) {
		return FW_ERR_INVALID_ARG;
	}
	*job = (struct damage_job){
		.cfg = *cfg, .samples = samples, .table = table, .hal = hal, .arena = a,
		.flags = flags, .d_tile = d_tile, .train = train, .phase = DJ_NORM, .pass = 1u,
		.status = FW_ERR_BUSY,
	};
	/* a tile takes what every mode's solve can take (Q62 holds fewer points than Q30) */
	for (uint32_t m = 0; m < cfg->modes; m++) {
		const uint32_t cap = tgp_points_max(cfg->noise_ratio[m]);
		job->cfg.tile_points = job->cfg.tile_points < cap ? job->cfg.tile_points : cap;
	}
	job->tiles_x = (table->cells_x + cfg->tile_cells - 1u) / cfg->tile_cells;
	job->tiles_y = (table->cells_y + cfg->tile_cells - 1u) / cfg->tile_cells;
	job->cell_x_um = (float)table->plate_x_um / (float)table->cells_x;
	job->cell_y_um = (float)table->plate_y_um / (float)table->cells_y;
	uint32_t wsum = 0;
	for (uint32_t m = 0; m < cfg->modes; m++) {
		wsum += table->weight_q15[m];
	}
	for (uint32_t m = 0; m < cfg->modes; m++) {
		job->weight[m] = (float)table->weight_q15[m] / (float)wsum;
	}
	for (uint32_t k = 0; k < (cells + 7u) / 8u; k++) {
		flags[k] = 0u;
	}
	job->stats.cells = cells;
	job->stats.tiles = job->tiles_x * job->tiles_y;
	job->stats.points_min = UINT32_MAX;
	arena_mark(a, &job->mark);
	return FW_OK;
}

int32_t damage_job_d_out(struct damage_job *job, float *d, uint32_t count)
{
	if (job == NULL || job->phase == DJ_IDLE ||
	    count != job->table->cells_x * job->table->cells_y) {
		return FW_ERR_INVALID_ARG;
	}
	job->d_out = d;
	return FW_OK;
}

static int32_t job_fail(struct damage_job *job, int32_t status)
{
	arena_release(job->arena, job->mark);
	job->phase = DJ_DONE;
	job->status = status;
	return status;
}

static int16_t *sample_words(const struct damage_job *job, uint32_t i)
{
	return &job->samples->words[i * job->samples->stride];
}

static int has_values(const int16_t *w)
{
	return w[2] != MODE_SAMPLES_NO_VALUE;
}

/* ---- prepare --------------------------------------------------------------------------------- */

/* The prior at sample i (Q12 word units). */
static int32_t prior_at(const struct damage_job *job, const int16_t *w, int32_t *p)
{
	return prior_table_values(job->table, job->hal, (int32_t)w[0] * 1000, (int32_t)w[1] * 1000, p);
}

static int32_t norm_samples(struct damage_job *job, uint32_t count)
{
	int32_t p[BANDS_MAX];
	for (uint32_t i = job->pos; i < job->pos + count; i++) {
		const int16_t *w = sample_words(job, i);
		if (!has_values(w)) {
			continue;
		}
		const int32_t st = prior_at(job, w, p);
		if (st != FW_OK) {
			return st;
		}
		for (uint32_t m = 0; m < job->cfg.modes; m++) {
			const int64_t v = w[2u + m];
			job->sum_phi2[m] += v * v;
			job->sum_phi_prior[m] += v * p[m];
			job->sum_prior2[m] += (uint64_t)((int64_t)p[m] * p[m]);
		}
		job->stats.samples++;
	}
	return FW_OK;
}

/* d of sample i, mode m, in float: s phi / |phi| - prior / |prior|. */
static float diff_of(const struct damage_job *job, const int16_t *w, const int32_t *p, uint32_t m)
{
	return (float)w[2u + m] * job->scale_phi[m] - (float)p[m] * job->scale_prior[m];
}

static void norms_done(struct damage_job *job)
{
	for (uint32_t m = 0; m < job->cfg.modes; m++) {
		const float nphi = est_sqrtf(est_i64_ldexpf(job->sum_phi2[m], 0));
		const float npri = est_sqrtf(est_u64_ldexpf(job->sum_prior2[m], 0));
		const int32_t sign = job->sum_phi_prior[m] < 0 ? -1 : 1;
		job->stats.sign[m] = sign;
		job->scale_phi[m] = nphi > 0.0f ? (float)sign / nphi : 0.0f;
		job->scale_prior[m] = npri > 0.0f ? 1.0f / npri : 0.0f;
		job->d_max[m] = 0.0f;
	}
}

static int32_t dmax_samples(struct damage_job *job, uint32_t count)
{
	int32_t p[BANDS_MAX];
	for (uint32_t i = job->pos; i < job->pos + count; i++) {
		const int16_t *w = sample_words(job, i);
		if (!has_values(w)) {
			continue;
		}
		const int32_t st = prior_at(job, w, p);
		if (st != FW_OK) {
			return st;
		}
		for (uint32_t m = 0; m < job->cfg.modes; m++) {
			float d = diff_of(job, w, p, m);
			d = d < 0.0f ? -d : d;
			job->d_max[m] = d > job->d_max[m] ? d : job->d_max[m];
		}
	}
	return FW_OK;
}

static void dscale_done(struct damage_job *job)
{
	for (uint32_t m = 0; m < job->cfg.modes; m++) {
		/* the largest |d| in 16384..32767 words */
		job->d_exp[m] = job->d_max[m] > 0.0f ? est_exponent_of(job->d_max[m]) - 14 : 0;
		job->samples->exp[m] = (int8_t)(job->d_exp[m] < -127 ? -127 : job->d_exp[m]);
	}
}

static int32_t dstore_samples(struct damage_job *job, uint32_t count)
{
	int32_t p[BANDS_MAX];
	for (uint32_t i = job->pos; i < job->pos + count; i++) {
		int16_t *w = sample_words(job, i);
		if (!has_values(w)) {
			continue;
		}
		const int32_t st = prior_at(job, w, p);
		if (st != FW_OK) {
			return st;
		}
		int16_t out[BANDS_MAX];
		for (uint32_t m = 0; m < job->cfg.modes; m++) {
			float q = est_ldexpf(diff_of(job, w, p, m), -job->d_exp[m]);
			q = q < 0.0f ? q - 0.5f : q + 0.5f;
			int32_t v = (int32_t)q;
			out[m] = (int16_t)(v > 32767 ? 32767 : (v < -32767 ? -32767 : v));
		}
		for (uint32_t m = 0; m < job->cfg.modes; m++) {
			w[2u + m] = out[m];
		}
	}
	return FW_OK;
}

/* ---- tiles ----------------------------------------------------------------------------------- */

/* The coordinate of cell edge k along an axis of `cells` cells over `plate_um`, rounded. */
static int32_t edge_um(uint32_t k, uint32_t plate_um, uint32_t cells)
{
	return (int32_t)(((uint64_t)k * plate_um * 2u + cells) / (2u * cells));
}

/* The centre of cell k (k may be -1 or cells: the ghost ring), rounded. */
static int32_t centre_um(int32_t k, uint32_t plate_um, uint32_t cells)
{
	const int64_t num = (2 * (int64_t)k + 1) * (int64_t)plate_um;
	const int64_t den = 2 * (int64_t)cells;
	/* round half up, for negative numerators too */
	return (int32_t)((num >= 0 ? num + den / 2 : num - den / 2 + 1) / den);
}

static void tile_begin(struct damage_job *job)
{
	const uint32_t tx = job->tile % job->tiles_x;
	const uint32_t ty = job->tile / job->tiles_x;
	const uint32_t t = job->cfg.tile_cells;
	const struct prior_table *tb = job->table;

	job->i0 = tx * t;
	job->i1 = job->i0 + t < tb->cells_x ? job->i0 + t : tb->cells_x;
	job->j0 = ty * t;
	job->j1 = job->j0 + t < tb->cells_y ? job->j0 + t : tb->cells_y;
	job->box_um[0] = edge_um(job->i0, tb->plate_x_um, tb->cells_x);
	job->box_um[1] = edge_um(job->i1, tb->plate_x_um, tb->cells_x);
	job->box_um[2] = edge_um(job->j0, tb->plate_y_um, tb->cells_y);
	job->box_um[3] = edge_um(job->j1, tb->plate_y_um, tb->cells_y);
	for (uint32_t a = 0; a < job->i1 - job->i0 + 2u; a++) {
		job->grid_x_um[a] = centre_um((int32_t)(job->i0 + a) - 1, tb->plate_x_um, tb->cells_x);
	}
	for (uint32_t b = 0; b < job->j1 - job->j0 + 2u; b++) {
		job->grid_y_um[b] = centre_um((int32_t)(job->j0 + b) - 1, tb->plate_y_um, tb->cells_y);
	}
	const uint32_t cells = (job->i1 - job->i0) * (job->j1 - job->j0);
	for (uint32_t c = 0; c < cells; c++) {
		job->d_tile[c] = 0.0f;
	}
	job->n_train = 0u;
	job->n_candidates = 0u;
	job->mode = 0u;
	job->pos = 0u;
}

/* Distance outside [lo, hi] (0 inside), um. */
static int64_t outside(int64_t c, int64_t lo, int64_t hi)
{
	return c < lo ? lo - c : (c > hi ? c - hi : 0);
}

/* Samples [pos, pos + count) as candidates of the tile: the nearest tile_points kept, sorted
 * by (distance outside, distance to the centre, index). Returns the slots shifted. */
static uint32_t select_samples(struct damage_job *job, uint32_t count)
{
	const int64_t x0 = job->box_um[0], x1 = job->box_um[1];
	const int64_t y0 = job->box_um[2], y1 = job->box_um[3];
	const int64_t reach = job->cfg.tile_reach_um;
	const uint32_t cap = job->cfg.tile_points;
	uint64_t *kout = job->keys;
	uint64_t *kcen = job->keys + cap;
	uint32_t shifts = 0;

	for (uint32_t i = job->pos; i < job->pos + count; i++) {
		const int16_t *w = sample_words(job, i);
		if (!has_values(w)) {
			continue;
		}
		const int64_t x = (int64_t)w[0] * 1000;
		const int64_t y = (int64_t)w[1] * 1000;
		const int64_t dx = outside(x, x0, x1);
		const int64_t dy = outside(y, y0, y1);
		if (dx > reach || dy > reach) {
			continue;
		}
		job->n_candidates++;
		/* doubled coordinates keep the centre an integer */
		const int64_t cx = 2 * x - (x0 + x1);
		const int64_t cy = 2 * y - (y0 + y1);
		const uint64_t ko = (uint64_t)(dx * dx + dy * dy);
		const uint64_t kc = (uint64_t)(cx * cx + cy * cy);
		uint32_t n = job->n_train;
		if (n == cap) {
			/* full: only a nearer one gets in (a later index never beats an equal key) */
			if (ko > kout[n - 1u] || (ko == kout[n - 1u] && kc >= kcen[n - 1u])) {
				continue;
			}
			n--; /* the last one drops out */
		}
		uint32_t k = n;
		while (k > 0u && (kout[k - 1u] > ko || (kout[k - 1u] == ko && kcen[k - 1u] > kc))) {
			kout[k] = kout[k - 1u];
			kcen[k] = kcen[k - 1u];
			job->train[k] = job->train[k - 1u];
			k--;
			shifts++;
		}
		kout[k] = ko;
		kcen[k] = kc;
		job->train[k] = (uint16_t)i;
		job->n_train = n + 1u;
	}
	return shifts;
}

static float combine(uint32_t how, float kxx, float kyy, float kxy)
{
	const float axx = kxx < 0.0f ? -kxx : kxx;
	const float ayy = kyy < 0.0f ? -kyy : kyy;
	switch (how) {
	case DAMAGE_COMBINE_X:
		return axx;
	case DAMAGE_COMBINE_Y:
		return ayy;
	case DAMAGE_COMBINE_LAPLACIAN: {
		const float s = kxx + kyy;
		return s < 0.0f ? -s : s;
	}
	case DAMAGE_COMBINE_FROBENIUS:
		return est_sqrtf(kxx * kxx + kyy * kyy + 2.0f * kxy * kxy);
	default:
		return axx + ayy;
	}
}

/* Cells [pos, pos + count) of the tile (in row-major order of the tile: i, then j): the mode's
 * curvature from the GP's grid, weighted into D. */
static void curvature_cells(struct damage_job *job, uint32_t count, const int64_t *mean,
			    int32_t mean_exp)
{
	const uint32_t h = job->j1 - job->j0;
	const uint32_t nb = h + 2u;
	const float dx_m = job->cell_x_um * 1e-6f;
	const float dy_m = job->cell_y_um * 1e-6f;
	const float sxx = 1.0f / (dx_m * dx_m);
	const float syy = 1.0f / (dy_m * dy_m);
	const float sxy = 1.0f / (4.0f * dx_m * dy_m);
	const float w = job->weight[job->mode];

	for (uint32_t c = job->pos; c < job->pos + count; c++) {
		const uint32_t a = c / h + 1u;
		const uint32_t b = c % h + 1u;
		const int64_t *m0 = &mean[a * nb + b];
		const int64_t cxx = mean[(a - 1u) * nb + b] - 2 * m0[0] + mean[(a + 1u) * nb + b];
		const int64_t cyy = m0[-1] - 2 * m0[0] + m0[1];
		const int64_t cxy = mean[(a + 1u) * nb + b + 1u] - mean[(a + 1u) * nb + b - 1u] -
				    mean[(a - 1u) * nb + b + 1u] + mean[(a - 1u) * nb + b - 1u];
		const float kxx = est_i64_ldexpf(cxx, mean_exp) * sxx;
		const float kyy = est_i64_ldexpf(cyy, mean_exp) * syy;
		const float kxy = est_i64_ldexpf(cxy, mean_exp) * sxy;
		job->d_tile[c] += w * combine(job->cfg.combine, kxx, kyy, kxy);
	}
}

/* Kahan: *sum += v with the running compensation *c. */
static void kahan_add(float *sum, float *c, float v)
{
	const float y = v - *c;
	const float t = *sum + y;
	*c = (t - *sum) - y;
	*sum = t;
}

static void tile_end_cells(struct damage_job *job, uint32_t count)
{
	const uint32_t h = job->j1 - job->j0;
	const uint32_t cells_x = job->table->cells_x;
	for (uint32_t c = job->pos; c < job->pos + count; c++) {
		const float d = job->d_tile[c];
		const uint32_t i = job->i0 + c / h;
		const uint32_t j = job->j0 + c % h;
		if (job->pass == 1u) {
			kahan_add(&job->sum_d, &job->sum_d_c, d);
			kahan_add(&job->sum_d2, &job->sum_d2_c, d * d);
			job->stats.max_d = d > job->stats.max_d ? d : job->stats.max_d;
			if (job->d_out != NULL) {
				job->d_out[i * job->table->cells_y + j] = d;
			}
		} else if (job->stats.std_d > 0.0f && d > job->stats.threshold) {
			const uint32_t bit = j * cells_x + i;
			job->flags[bit / 8u] |= (uint8_t)(1u << (bit % 8u));
			job->stats.cells_flagged++;
		}
	}
}

static void threshold(struct damage_job *job)
{
	const float n = (float)job->stats.cells;
	const float mean = job->sum_d / n;
	float var = job->sum_d2 / n - mean * mean;
	var = var > 0.0f ? var : 0.0f;
	job->stats.mean_d = mean;
	job->stats.std_d = est_sqrtf(var);
	job->stats.threshold = mean + job->cfg.theta_z * job->stats.std_d;
}

/* ---- the job --------------------------------------------------------------------------------- */

/* A slice over the store's samples of `kind`; *done when the phase's last sample is done. */
static int32_t sample_slice(struct damage_job *job, struct work_budget *budget, uint32_t kind,
			    int32_t (*fn)(struct damage_job *, uint32_t), int *done)
{
	const uint32_t total = job->samples->count;
	*done = 0;
	if (job->pos == total) {
		*done = 1;
		return FW_OK;
	}
	const uint32_t units = cost_affordable_units(budget, kind, 0u, total - job->pos);
	if (units == 0u) {
		return FW_ERR_BUSY;
	}
	const int32_t st = fn(job, units);
	cost_charge(budget, kind, units, 0u);
	if (st != FW_OK) {
		return st;
	}
	job->pos += units;
	*done = job->pos == total;
	return FW_OK;
}

int32_t damage_job_step(struct damage_job *job, struct work_budget *budget)
{
	int done = 0;
	int32_t st;
	uint32_t units;

	if (job == NULL || budget == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (job->phase == DJ_IDLE) {
		return FW_ERR_STATE;
	}
	while (job->phase != DJ_DONE) {
		switch (job->phase) {
		case DJ_NORM:
			st = sample_slice(job, budget, COST_DAMAGE_NORM, norm_samples, &done);
			if (st == FW_ERR_BUSY) {
				return st;
			}
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			if (done) {
				if (job->stats.samples < DAMAGE_SAMPLES_MIN) {
					job->phase = DJ_DONE;
					job->status = FW_ERR_NOT_FOUND;
					return job->status;
				}
				job->phase = DJ_NORMS_DONE;
			}
			break;
		case DJ_NORMS_DONE:
			if (!cost_affords(budget, COST_DAMAGE_SCALE, job->cfg.modes, 0u)) {
				return FW_ERR_BUSY;
			}
			norms_done(job);
			cost_charge(budget, COST_DAMAGE_SCALE, job->cfg.modes, 0u);
			job->pos = 0u;
			job->phase = DJ_DMAX;
			break;
		case DJ_DMAX:
			st = sample_slice(job, budget, COST_DAMAGE_DIFF, dmax_samples, &done);
			if (st == FW_ERR_BUSY) {
				return st;
			}
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			if (done) {
				job->phase = DJ_DSCALE_DONE;
			}
			break;
		case DJ_DSCALE_DONE:
			/* the scales need no root and no division: the kind's fixed part */
			if (!cost_affords(budget, COST_DAMAGE_SCALE, 0u, 0u)) {
				return FW_ERR_BUSY;
			}
			dscale_done(job);
			cost_charge(budget, COST_DAMAGE_SCALE, 0u, 0u);
			job->pos = 0u;
			job->phase = DJ_DSTORE;
			break;
		case DJ_DSTORE:
			st = sample_slice(job, budget, COST_DAMAGE_DIFF, dstore_samples, &done);
			if (st == FW_ERR_BUSY) {
				return st;
			}
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			if (done) {
				job->tile = 0u;
				job->phase = DJ_TILE;
			}
			break;
		case DJ_TILE: {
			if (!cost_affords(budget, COST_DAMAGE_TILE_BEGIN, job->cfg.tile_cells * job->cfg.tile_cells, 0u)) {
				return FW_ERR_BUSY;
			}
			tile_begin(job);
			void *p = NULL;
			st = arena_alloc(job->arena, 16u * job->cfg.tile_points, 8u, &p);
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			job->keys = (uint64_t *)p;
			cost_charge(budget, COST_DAMAGE_TILE_BEGIN, (job->i1 - job->i0) * (job->j1 - job->j0), 0u);
			job->phase = DJ_SELECT;
			break;
		}
		case DJ_SELECT: {
			const uint32_t total = job->samples->count;
			if (job->pos < total) {
				/* sized for the worst case, every sample shifting every slot */
				units = cost_affordable_units(budget, COST_DAMAGE_SELECT,
							      256u * job->cfg.tile_points, total - job->pos);
				if (units == 0u) {
					return FW_ERR_BUSY;
				}
				const uint32_t shifts = select_samples(job, units);
				cost_charge(budget, COST_DAMAGE_SELECT, units, shifts);
				job->pos += units;
				break;
			}
			arena_release(job->arena, job->mark);
			job->keys = NULL;
			if (job->pass == 1u) {
				job->stats.points_min = job->n_train < job->stats.points_min ? job->n_train
											 : job->stats.points_min;
				job->stats.points_max = job->n_train > job->stats.points_max ? job->n_train
											 : job->stats.points_max;
				job->stats.capped += job->n_candidates > job->n_train ? 1u : 0u;
			}
			job->mode = 0u;
			job->phase = DJ_GP;
			job->gp.phase = 0u;
			break;
		}
		case DJ_GP: {
			if (job->gp.phase == 0u) {
				const struct tgp_kernel k = {job->cfg.length_um[job->mode],
							     job->cfg.noise_ratio[job->mode]};
				const int32_t ox = (job->box_um[0] + job->box_um[1]) / 2;
				const int32_t oy = (job->box_um[2] + job->box_um[3]) / 2;
				st = tgp_job_begin(&job->gp, job->arena, &k, job->samples->words,
						   job->samples->stride, 2u + job->mode, job->samples->exp[job->mode],
						   job->train, job->n_train, ox, oy, job->grid_x_um,
						   job->i1 - job->i0 + 2u, job->grid_y_um, job->j1 - job->j0 + 2u);
				if (st != FW_OK) {
					return job_fail(job, st);
				}
			}
			st = tgp_job_step(&job->gp, budget);
			if (st == FW_ERR_BUSY) {
				return st;
			}
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			job->pos = 0u;
			job->phase = DJ_CURVATURE;
			break;
		}
		case DJ_CURVATURE: {
			const int64_t *mean = NULL;
			int32_t mean_exp = 0;
			const uint32_t cells = (job->i1 - job->i0) * (job->j1 - job->j0);
			(void)tgp_job_finish(&job->gp, &mean, &mean_exp);
			units = cost_affordable_units(budget, COST_DAMAGE_CURVATURE,
						      job->cfg.combine == DAMAGE_COMBINE_FROBENIUS ? 256u : 0u,
						      cells - job->pos);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			curvature_cells(job, units, mean, mean_exp);
			cost_charge(budget, COST_DAMAGE_CURVATURE, units,
				    job->cfg.combine == DAMAGE_COMBINE_FROBENIUS ? units : 0u);
			job->pos += units;
			if (job->pos < cells) {
				break;
			}
			(void)tgp_job_release(&job->gp);
			job->gp.phase = 0u;
			job->pos = 0u;
			job->mode++;
			job->phase = job->mode < job->cfg.modes ? DJ_GP : DJ_TILE_END;
			break;
		}
		case DJ_TILE_END: {
			const uint32_t cells = (job->i1 - job->i0) * (job->j1 - job->j0);
			const uint32_t kind = job->pass == 1u ? COST_DAMAGE_SUMS : COST_DAMAGE_FLAGS;
			units = cost_affordable_units(budget, kind, 0u, cells - job->pos);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			tile_end_cells(job, units);
			cost_charge(budget, kind, units, 0u);
			job->pos += units;
			if (job->pos < cells) {
				break;
			}
			job->pos = 0u;
			job->tile++;
			if (job->tile < job->tiles_x * job->tiles_y) {
				job->phase = DJ_TILE;
				break;
			}
			job->stats.passes_done = job->pass;
			job->phase = job->pass == 1u ? DJ_THRESHOLD : DJ_DONE;
			if (job->phase == DJ_DONE) {
				job->status = FW_OK;
			}
			break;
		}
		default: /* DJ_THRESHOLD */
			if (!cost_affords(budget, COST_DAMAGE_THRESHOLD, 1u, 0u)) {
				return FW_ERR_BUSY;
			}
			threshold(job);
			cost_charge(budget, COST_DAMAGE_THRESHOLD, 1u, 0u);
			job->pass = 2u;
			job->tile = 0u;
			job->phase = DJ_TILE;
			break;
		}
	}
	return job->status;
}

int32_t damage_job_finish(const struct damage_job *job, struct damage_stats *stats)
{
	if (job == NULL || stats == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (job->phase == DJ_IDLE) {
		return FW_ERR_STATE;
	}
	*stats = job->stats;
	if (stats->points_min == UINT32_MAX) {
		stats->points_min = 0u;
	}
	return job->phase == DJ_DONE ? job->status : FW_ERR_STATE;
}
