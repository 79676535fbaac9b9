/*
 * The estimation's Gaussian process on one tile: the posterior mean of a field (the difference
 * phi - phi_prior of one mode) at the samples nearest to the tile, evaluated on a grid of
 * points (the tile's cell centres and a ring of ghost centres). docs/estimation.md §5.4-5.5;
 * the float64 reference is host/estimation/gp.py and tiled.py.
 *
 * Model: mean(x*) = k*^T (K + sigma_n^2 I)^-1 y with k(x, x') = sigma_v^2 exp(-|x - x'|^2 /
 * (2 l^2)). It depends on sigma_v and sigma_n only through r = sigma_n / sigma_v: with the
 * correlation c = k / sigma_v^2 and rho = 1 / (1 + r^2), eps = r^2 / (1 + r^2), the solve is on
 * A = rho C + eps I, which has unit diagonal, every eigenvalue >= eps and every entry, every
 * entry of its Cholesky factor in [-1, 1]; mean(x*) = (rho c*)^T A^-1 y.
 *
 * Two number formats, chosen by r (both exact integer arithmetic: host and target compute the
 * same bits):
 *
 * Q30, for r >= 2^-TGP_Q30_RATIO_MIN_LOG2 (2^-5 = 0.031; the default r = 0.2 and every ratio
 * the study recommends, 0.1 to 0.3). The navigation GP's own fixed point (swarmfw/gp.h, gp_internal.h: Q24
 * coordinates, Q30 kernel values and factor, Q60 sums, its Cholesky and forward solve with
 * their fitted costs), which the study measured on these tiles: 3e-5 of D against float64
 * (docs/estimation.md §4.7). Up to TGP_POINTS_MAX points (the factor 8.3 KB). Its pivots are
 * >= eps and it keeps 2^-30 of them: the mean's error grows like 2^-30 / eps, 1e-6 of its spread
 * at r = 2^-5 (4e-4 at the navigation GP's own floor, 2^-10): below 2^-5 the Q62 path takes
 * over.
 *
 * Q62, for r below that: down to the paper's Table I ratios (r = 4.6e-7 and 1.1e-6) and
 * r = 2^-TGP_RATIO_MIN_LOG2. The pivots of A are >= eps = r^2 / (1 + r^2), 2^-42 at the paper's
 * ratio: Q30 and float32 cannot factor A there (float32 fails in 10 of 10 cases, §4.7), float64
 * can (2^-53). Every stored number is int64 Q62 (resolution 2^-62: eight bits finer than
 * float64 on entries of magnitude <= 1), every dot product is summed exactly in 128 bits, so the
 * smallest pivot keeps at least 14 bits even at r = 2^-24 (pivots 2^-48, the summed rounding of a
 * row about n 2^-62). exp() is Q62 (tables and a degree-7 polynomial, error below 2^-59);
 * coordinates are integer micrometres, squared distances exact. Up to TGP_POINTS_MAX_Q62 points
 * (the factor in int64 takes 14.6 KB of the 16 KB arena), at about ten times the Q30 path's
 * cycles: sound, and slow, at a ratio that detects nothing (docs/estimation.md §4.2).
 *
 * Both solve z = L^-1 y and alpha = L^-T z with headroom chosen by a bound (|z| <= sqrt(n /
 * eps), |alpha| <= |z| / sqrt(eps)) and then tightened by a second pass, and evaluate the mean
 * as sum_i (rho c(x*, x_i)) alpha_i with the kernel's separability, c = e_x e_y: a grid of na x nb
 * queries needs (na + nb) n exponentials, not na nb n. At r = 0.2 the results equal float64 to
 * better than 1e-9 of the mean's spread (Q30; Q62: 1e-15); at the paper's ratios the Q62 path is
 * closer to the 60-digit answer than float64 is (tests/kernels/test_estimation_tile_gp.py).
 *
 * Memory (the arena): tgp_arena_bytes(n, r) while factoring; the factor is given back before the
 * grid is evaluated.
 *
 * The job works in slices (swarmfw/work.h). Q30: COST_TGP_Q30_SETUP (by grid coordinates),
 * COST_TGP_Q30_CONVERT (by
 * points), the navigation GP's COST_GP_CHOL_COLUMNS, COST_GP_CHOL_PIVOT and COST_GP_SOLVE_ROWS,
 * COST_TGP_Q30_BACK (by rows, inner: multiply-adds), COST_TGP_Q30_FACTORS (by exponentials of the
 * grid's x factors), COST_TGP_Q30_BETA (by points, per grid column), COST_TGP_Q30_MEAN (by
 * queries, inner: multiply-adds). Q62: COST_TGP_SETUP, COST_TGP_CONVERT, COST_TGP_CHOL_COLUMNS,
 * COST_TGP_CHOL_PIVOT, COST_TGP_FORWARD, COST_TGP_BACK, COST_TGP_FACTORS, COST_TGP_BETA,
 * COST_TGP_MEAN, with the same units.
 */
#ifndef SWARMFW_TILE_GP_H
#define SWARMFW_TILE_GP_H

#include <stdint.h>

#include "swarmfw/arena.h"
#include "swarmfw/gp.h"
#include "swarmfw/work.h"

/* Training points of one tile at most: Q30 (the navigation GP's GP_MAX_TRAIN), Q62 (the
 * arena's 16 KB). */
#define TGP_POINTS_MAX 64
#define TGP_POINTS_MAX_Q62 60
/* The noise ratio r = sigma_n / sigma_v must be within [2^-TGP_RATIO_MIN_LOG2, TGP_RATIO_MAX]. */
#define TGP_RATIO_MIN_LOG2 24
#define TGP_RATIO_MAX 16
/* Length scales, micrometres. */
#define TGP_LENGTH_MIN_UM 1000
#define TGP_LENGTH_MAX_UM 10000000
/* Queries along each axis of the grid at most. */
#define TGP_GRID_MAX 22
/* Coordinates (training points, grid, origin) within this many micrometres of the origin:
 * squared distances stay below 2^44. */
#define TGP_COORD_MAX_UM 2000000

struct tgp_kernel {
	uint32_t length_um; /* l, TGP_LENGTH_MIN_UM..TGP_LENGTH_MAX_UM */
	float noise_ratio;  /* r = sigma_n / sigma_v */
};

/* FW_OK; FW_ERR_INVALID_ARG for NULL, a length out of range, or a ratio that is not finite or
 * outside [2^-TGP_RATIO_MIN_LOG2, TGP_RATIO_MAX]. */
int32_t tgp_kernel_check(const struct tgp_kernel *kernel);

/* Below r = 2^-TGP_Q30_RATIO_MIN_LOG2 the mean is solved in Q62. */
#define TGP_Q30_RATIO_MIN_LOG2 5

/* 1 when a kernel of this ratio solves in Q62 (r < 2^-TGP_Q30_RATIO_MIN_LOG2), 0 in Q30. */
uint32_t tgp_wide(float noise_ratio);

/* Training points a kernel of this ratio takes at most (TGP_POINTS_MAX or _Q62). */
uint32_t tgp_points_max(float noise_ratio);

/* Arena bytes a job of n points takes at most while it factors (alignment included). */
uint32_t tgp_arena_bytes(uint32_t n, float noise_ratio);

/* exp(-t) in Q62 for t in Q58 (t >= 43: 0). Pure; exposed for the tests. */
uint64_t tgp_exp_q62(uint64_t t_q58);

/* The job's state between steps: treat as opaque. */
struct tgp_job {
	struct arena *arena;
	const int16_t *samples;   /* per sample `stride` int16: x_mm, y_mm at 0 and 1, the value at value_index */
	const uint16_t *index;    /* the n training samples */
	const int32_t *grid_x_um; /* na query abscissae */
	const int32_t *grid_y_um; /* nb query ordinates */
	uint32_t stride;
	uint32_t value_index;
	int32_t value_exp;        /* value = int16 * 2^value_exp */
	uint32_t n;
	uint32_t na;
	uint32_t nb;
	uint32_t wide;            /* 1: Q62, 0: Q30 */
	float noise_ratio;
	int32_t origin_x_um;
	int32_t origin_y_um;
	uint64_t kinv;            /* t_q58 = (d2_um2 kinv) >> 26 */
	int64_t rho_q62;          /* 1 / (1 + r^2) */
	int64_t eps_q62;          /* r^2 / (1 + r^2) */
	uint32_t eps_bits;        /* bits of eps_q62 */
	uint32_t mark;            /* arena fill on entry */
	uint32_t mark_factor;     /* ... after u and v: the factor's arrays start here */
	int32_t *u;               /* 2n: the points, um relative to the origin */
	int64_t *v;               /* n: y, then z, then alpha (in place) */
	int64_t *chol;            /* n (n + 1) / 2: packed L, Q62 */
	uint64_t *inv;            /* n: 2^(62 + bits_i) / L_ii, rounded */
	uint8_t *bits;            /* n: bits of L_ii (Q62) */
	int64_t *ex;              /* na n: rho-free x factors, Q62 (after the factor is given back) */
	int64_t *beta;            /* n: the current column's rho e_y alpha, Q(58 - h_alpha) */
	int64_t *mean;            /* na nb: the result */
	/* Q30 */
	uint32_t length_um;
	struct gp_fixed fx;       /* the navigation GP's constants of the kernel */
	struct gp_model model;    /* its factor (chol, z in the arena) */
	struct gp_factor_job factor;
	int32_t *u30;             /* 2n: Q24 length scales from the origin */
	int32_t *y30;             /* n: y in Q30, then alpha */
	int32_t *ex30;            /* na n: e_x, Q30 */
	int32_t *beta30;          /* n: rho e_y alpha, Q(30 - h_alpha) */
	int32_t grid_x_q24[TGP_GRID_MAX]; /* the grid in Q24 length scales from the origin */
	int32_t grid_y_q24[TGP_GRID_MAX];
	uint32_t phase;
	uint32_t i;               /* row (or point, column) under way */
	uint32_t j;               /* column of row i (Cholesky), query of the column (mean) */
	uint32_t pass;            /* 1 or 2: the solves' headroom passes */
	int32_t h_z;              /* headroom of z: z_q = z 2^(62 - h_z) */
	int32_t h_alpha;          /* headroom of alpha */
	int32_t h_mean;           /* bound of |mean|: 2^h_mean */
	uint32_t vmax_bits;       /* bits of the largest |z| or |alpha| of the pass so far */
	int32_t mean_exp;         /* mean = mean_q 2^mean_exp */
	int32_t status;           /* FW_ERR_BUSY while running, then the result */
};

/*
 * Starts the posterior mean at the grid (grid_x_um[a], grid_y_um[b]) of the GP fitted to the
 * n samples index[0..n-1] of `samples` (int16 words, `stride` per sample: x and y in mm at 0 and
 * 1, the value v at value_index, value = v 2^value_exp). Coordinates are taken relative to the
 * origin (the tile's centre). The inputs must stay put until the job is done; nothing else may
 * allocate from the arena meanwhile. Returns FW_OK; FW_ERR_INVALID_ARG for NULL pointers, a
 * kernel tgp_kernel_check() refuses, a stride below 3 or a value_index below 2, na or nb of 0
 * or above TGP_GRID_MAX, or a coordinate beyond TGP_COORD_MAX_UM of the origin (the steps find
 * the samples' ones); FW_ERR_NO_MEMORY for n > TGP_POINTS_MAX (nothing is allocated before the
 * first step), or n > TGP_POINTS_MAX_Q62 for a Q62 ratio.
 */
int32_t tgp_job_begin(struct tgp_job *job, struct arena *a, const struct tgp_kernel *kernel,
		      const int16_t *samples, uint32_t stride, uint32_t value_index, int32_t value_exp,
		      const uint16_t *index, uint32_t n, int32_t origin_x_um, int32_t origin_y_um,
		      const int32_t *grid_x_um, uint32_t na, const int32_t *grid_y_um, uint32_t nb);

/* Works while the budget affords the next slice. FW_ERR_BUSY (more to do), FW_OK (done),
 * FW_ERR_INVALID_ARG (a sample beyond TGP_COORD_MAX_UM), FW_ERR_NO_MEMORY (the arena is too
 * small), FW_ERR_NUMERIC (a pivot below eps / 2: the factorization failed), FW_ERR_STATE (never
 * begun). On failure the arena is given back to its fill on entry. */
int32_t tgp_job_step(struct tgp_job *job, struct work_budget *budget);

/*
 * The result once done: *mean points at na nb int64 in the arena, mean[a nb + b] 2^(*mean_exp)
 * the posterior mean at (grid_x_um[a], grid_y_um[b]) (n = 0: the prior, 0), valid until the
 * arena is given back to the job's mark (tgp_job_release). Returns FW_OK, the job's failure, or
 * FW_ERR_STATE while it runs.
 */
int32_t tgp_job_finish(const struct tgp_job *job, const int64_t **mean, int32_t *mean_exp);

/* Gives the job's arena back (to its fill on entry). */
int32_t tgp_job_release(struct tgp_job *job);

#endif /* SWARMFW_TILE_GP_H */
