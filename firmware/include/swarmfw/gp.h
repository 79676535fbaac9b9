/*
 * Small Gaussian process for navigation (paper §IV-C, §IV-D, Algorithm 1 lines 15-23).
 *
 * Model: phi ~ GP(0, k), k(x, x') = sigma_v^2 exp(-|x - x'|^2 / (2 l^2)), observations with
 * noise variance sigma_n^2. Posterior at x*: mean k*^T (K + sigma_n^2 I)^-1 y and variance
 * k(x*, x*) - k*^T (K + sigma_n^2 I)^-1 k*.
 *
 * Number format. Inputs and outputs are float32 (metres, the units of y, variances in the
 * units of sigma_v^2); the work is fixed point, because the Cortex-M0+ has no FPU (a float32
 * multiply-add is ~180 instructions in software, an integer one a handful). Coordinates are
 * int32 in units of 2^-24 length scales relative to an origin; the kernel matrix is divided by
 * c = sigma_v^2 + sigma_n^2 so that its diagonal is 1 and every entry, every entry of its
 * Cholesky factor L and every entry of L^-1 k_star / c is in [-1, 1]: all are Q30 int32, products
 * are summed exactly in int64 (Q60). exp() is a table and polynomial evaluation accurate to
 * 1e-9, and divisions by the pivots use normalized reciprocals, so no float and no libm is
 * used inside: host and target produce the same bits. Variance = c (rho - |L^-1 k_star / c|^2),
 * rho = sigma_v^2 / c, in Q60 before the final conversion.
 *
 * Cholesky in packed storage: row i of L holds L[i][0..i] at chol[i (i + 1) / 2 + 0..i].
 */
#ifndef SWARMFW_GP_H
#define SWARMFW_GP_H

#include <stdint.h>

#include "swarmfw/arena.h"
#include "swarmfw/config.h"
#include "swarmfw/work.h"

/* sigma_n must be at least sigma_v * 2^-GP_MIN_NOISE_LOG2: the pivots of K + sigma_n^2 I are
 * then >= 2^-20 c, and Q30 keeps at least 20 bits of every one of them. */
#define GP_MIN_NOISE_LOG2 10

/* Coordinates (and radii) must be within GP_MAX_RANGE_LENGTHS length scales of the origin. */
#define GP_MAX_RANGE_LENGTHS 60

/* Target selection tries the configured radii, then doubles r_t and r_e once (paper). */
#define GP_SELECT_ATTEMPTS 2

/* Variances within 2^-GP_TIE_LOG2 (relative) of the largest are a tie; the first candidate of
 * a tie wins (so symmetric configurations choose as exact arithmetic would). */
#define GP_TIE_LOG2 20

/* Run-time kernel configuration (§V-A Stage I: sigma_v = 1, l = 0.1 m, sigma_n = 0.01). */
struct gp_kernel {
	float sigma_v;  /* signal standard deviation, > 0 */
	float length_m; /* length scale l in metres, > 0 */
	float sigma_n;  /* noise standard deviation, >= sigma_v * 2^-GP_MIN_NOISE_LOG2 */
};

/*
 * A fitted posterior. Made by gp_fit_f32(); its arrays live in the arena it was fitted from
 * and stay valid until that arena is released or reset. Treat as opaque.
 */
struct gp_model {
	uint32_t n;           /* training points */
	uint32_t has_mean;    /* 1 if fitted with values (the mean is available) */
	float origin_x_m;     /* coordinates are relative to this point */
	float origin_y_m;
	float q24_per_m;      /* 2^24 / l */
	float c;              /* sigma_v^2 + sigma_n^2 */
	int32_t rho_q30;      /* sigma_v^2 / c, Q30 (kernel values) */
	int64_t eps_q60;      /* sigma_n^2 / c = 1 - rho, Q60 (variances) */
	int32_t z_headroom;   /* z is stored as Q(30 - z_headroom) */
	float y_scale;        /* values were divided by this (their largest magnitude) */
	int32_t *u;           /* 2n: (x, y) of each training point, Q24 length scales */
	int32_t *chol;        /* n (n + 1) / 2: packed L, Q30 */
	int32_t *inv_mant;    /* n: 1 / L[i][i] = inv_mant[i] * 2^(inv_exp[i] - 29) */
	int32_t *inv_exp;     /* n */
	int32_t *z;           /* n: L^-1 (y / y_scale), Q(30 - z_headroom); NULL without values */
	int32_t *work;        /* n: scratch of gp_predict_f32 (one query at a time per model) */
};

/* Fixed-point constants derived from a checked struct gp_kernel (gp_fit_f32 and the jobs). */
struct gp_fixed {
	float q24_per_m; /* 2^24 / l */
	float m_per_q24; /* l / 2^24 */
	float c;         /* sigma_v^2 + sigma_n^2 */
	float eps;       /* sigma_n^2 / c: the smallest eigenvalue of the scaled matrix */
	int64_t eps_q60; /* eps, Q60 */
	int32_t rho_q30; /* sigma_v^2 / c = 1 - eps, Q30 */
};

/*
 * Checks a kernel configuration. Returns FW_OK; FW_ERR_INVALID_ARG for NULL; FW_ERR_NUMERIC
 * for a non-finite value; FW_ERR_INVALID_ARG for a value <= 0; FW_ERR_NUMERIC for
 * sigma_n < sigma_v * 2^-GP_MIN_NOISE_LOG2 (the solve would be too ill-conditioned).
 */
int32_t gp_kernel_check(const struct gp_kernel *kernel);

/*
 * Fits the posterior to n points xy_m[2i], xy_m[2i+1] (metres) with observed values values[i]
 * (NULL: variance only), relative to (origin_x_m, origin_y_m). Takes 4 (n(n+1)/2 + 5n) bytes
 * from `a`, 8n more with values (n = 64: 9600 bytes, 10112 with values), until `a` is released.
 * Returns FW_OK; FW_ERR_INVALID_ARG for NULL pointers (xy_m may be NULL when n == 0) or a
 * point farther than GP_MAX_RANGE_LENGTHS length scales from the origin; FW_ERR_NUMERIC for a
 * non-finite coordinate, value or parameter (see gp_kernel_check) or a failed factorization;
 * FW_ERR_NO_MEMORY for n > GP_MAX_TRAIN or an arena too small. On failure the arena is as on
 * entry.
 */
int32_t gp_fit_f32(struct gp_model *model, struct arena *a, const struct gp_kernel *kernel,
		   const float *xy_m, const float *values, uint32_t n, float origin_x_m,
		   float origin_y_m);

/*
 * Posterior mean (mean may be NULL; must be NULL for a model fitted without values) and
 * variance (var may be NULL) at `count` query points xy_m[2j], xy_m[2j+1]. A query farther
 * than GP_MAX_RANGE_LENGTHS length scales from the origin sees no training point (mean 0,
 * variance sigma_v^2). Returns FW_OK; FW_ERR_INVALID_ARG for NULL pointers or a mean asked of
 * a model without values; FW_ERR_NUMERIC for a non-finite query.
 */
int32_t gp_predict_f32(const struct gp_model *model, const float *xy_m, uint32_t count,
		       float *mean, float *var);

/* ---- resumable jobs (swarmfw/work.h) --------------------------------------------------------
 *
 * The same results as gp_fit_f32, gp_predict_f32 and gp_select_target_f32, bit for bit, in
 * slices of bounded work; the one-shot functions run these jobs to the end. Each job's
 * begin() does the checks that need no pass over the inputs and no work; step() works while
 * the budget affords the next slice (at least one slice for a budget with nothing spent),
 * charges each slice's modelled cycles (swarmfw/cost_model.h), and returns FW_ERR_BUSY when
 * there is more to do, FW_OK when done, or the failure the one-shot function would return;
 * finish() hands the result over. A job points at its inputs, its outputs and its arena,
 * which must stay put and unchanged until it is done; while a job runs, nothing else may
 * allocate from its arena. The structs are the job's whole state between steps: treat their
 * fields as opaque. Steps and finish return FW_ERR_INVALID_ARG for NULL pointers; steps of a
 * job never begun (or whose begin failed) return FW_ERR_STATE, and so does finish before the
 * job is done; steps of a job that is done return its result again and charge nothing.
 *
 * A kernel value is charged as computed in full: past 6.6 length scales it is 0 at a tenth of
 * the cost, so a query far from the training points costs less than charged.
 */

/* The factorization of a fit in progress: Cholesky row by row, then the solves for z. */
struct gp_factor_job {
	uint32_t phase;   /* what the next slice does */
	uint32_t i;       /* row under way */
	uint32_t j;       /* Cholesky: next column of row i */
	int32_t h;        /* solves: headroom of the pass under way */
	uint32_t zmax;    /* largest |z| of the first solve pass */
	uint32_t mark;    /* arena fill before the factor's arrays */
	const int32_t *y; /* scaled values (Q30), NULL without */
};

/* A query's solve L w = k(x*, X) / c in progress (w in the model's work array). */
struct gp_query {
	int64_t v;        /* rho - sum of w[k]^2 so far, Q60 */
	int32_t ux;       /* the query, Q24 */
	int32_t uy;
	uint32_t row;     /* rows done */
};

/*
 * gp_fit_f32 in slices: the inputs' checks (COST_GP_CHECK, by floats), the fixed-point
 * constants (COST_GP_SETUP), the conversion to Q24 (COST_GP_CONVERT, by points), Cholesky
 * entries (COST_GP_CHOL_COLUMNS, by columns of a row; COST_GP_CHOL_PIVOT) and the solves for
 * the mean (COST_GP_SOLVE_ROWS, by rows).
 */
struct gp_fit_job {
	struct gp_kernel kernel; /* copy */
	struct gp_fixed fx;
	struct gp_factor_job factor;
	struct gp_model *model;
	struct arena *arena;
	const float *xy_m;
	const float *values;
	uint32_t n;
	float origin_x_m;
	float origin_y_m;
	float y_max;             /* largest |value|; from the setup on, the values' scale */
	int32_t z_headroom;      /* headroom of the first solve pass (gp_z_headroom) */
	int32_t *u;              /* the Q24 coordinates (arena) */
	int32_t *y;              /* the scaled values (arena) */
	uint32_t mark;           /* arena fill on entry */
	uint32_t phase;
	uint32_t pos;            /* floats checked or points converted */
	uint32_t in_range;       /* 0 once a point lies beyond GP_MAX_RANGE_LENGTHS */
	int32_t status;          /* FW_ERR_BUSY while running, then the result */
};

/*
 * Starts fitting (gp_fit_f32's arguments; *model is filled by the steps). Returns FW_OK, or
 * what gp_fit_f32 returns for NULL pointers, the kernel, n > GP_MAX_TRAIN or a non-finite
 * origin (nothing is allocated then); the steps return the other failures of gp_fit_f32, with
 * the arena as on entry.
 */
int32_t gp_fit_job_begin(struct gp_fit_job *job, struct gp_model *model, struct arena *a,
			 const struct gp_kernel *kernel, const float *xy_m, const float *values,
			 uint32_t n, float origin_x_m, float origin_y_m);
int32_t gp_fit_job_step(struct gp_fit_job *job, struct work_budget *budget);
/* FW_OK when the model is fitted; the step's failure; FW_ERR_STATE while running. */
int32_t gp_fit_job_finish(const struct gp_fit_job *job);

/*
 * gp_predict_f32 in slices: the queries' checks (COST_GP_CHECK, by floats), then per query
 * its conversion (COST_GP_QUERY_START), its solve (COST_GP_VAR_ROWS, by rows) and its outputs
 * (COST_GP_QUERY_END). Uses the model's work array: one prediction at a time per model.
 */
struct gp_predict_job {
	const struct gp_model *model;
	const float *xy_m;
	uint32_t count;
	float *mean;
	float *var;
	float prior_var;      /* sigma_v^2: the variance far from every training point */
	struct gp_query query;
	uint32_t phase;
	uint32_t pos;         /* floats checked, then the query under way */
	int32_t status;       /* FW_ERR_BUSY while running, then the result */
};

/* Starts predicting (gp_predict_f32's arguments). Returns FW_OK, or FW_ERR_INVALID_ARG as
 * gp_predict_f32; a non-finite query is the steps' FW_ERR_NUMERIC, before any output. */
int32_t gp_predict_job_begin(struct gp_predict_job *job, const struct gp_model *model,
			     const float *xy_m, uint32_t count, float *mean, float *var);
int32_t gp_predict_job_step(struct gp_predict_job *job, struct work_budget *budget);
/* FW_OK when every output is written; the step's failure; FW_ERR_STATE while running. */
int32_t gp_predict_job_finish(const struct gp_predict_job *job);

/* Target selection (Algorithm 1, lines 15-23 and eq. 5). */
struct gp_select_config {
	struct gp_kernel kernel;
	float r_t_m;      /* r_t: candidates on rings up to this radius, > 0 */
	float r_e_m;      /* r_e: training points closer than this to x_k, > 0 */
	uint32_t steps;   /* s_t: rings and spokes, 1..GP_MAX_STEPS (s_t^2 candidates) */
	float theta_var;  /* theta_Sigma: a target's variance must exceed this */
	float theta_x_m;  /* theta_x: a target must be at least this far from every sample, >= 0 */
};

struct gp_target {
	float x_m;          /* the target (valid when FW_OK is returned) */
	float y_m;
	float variance;     /* posterior variance at the target */
	float max_variance; /* largest variance over the candidates that kept theta_x (last attempt) */
	uint32_t attempt;   /* 1: radii as configured, 2: doubled */
	uint32_t ring;      /* m: radius attempt * m * r_t / s_t, 1..s_t */
	uint32_t spoke;     /* n: angle 2 pi n / s_t, 1..s_t */
	uint32_t n_train;   /* training points of the last attempt (nearest GP_MAX_TRAIN kept) */
	uint32_t n_eligible; /* candidates of the last attempt at least theta_x from every sample */
};

/*
 * Chooses the next sampling location around x_k = (xk_m, yk_m) from the samples S at
 * samples_xy_m[2j], samples_xy_m[2j+1] (j < n_samples; the robot's own and received ones).
 *
 * Attempt i = 1, 2: candidates X* at radius i m r_t / s_t, angle 2 pi n / s_t (m, n = 1..s_t,
 * taken ring by ring, spoke by spoke); training points X = samples closer than i r_e to x_k,
 * the nearest GP_MAX_TRAIN of them (equal distances: the earlier sample); target = among the
 * candidates at distance >= theta_x from every sample of S, the one of largest variance if that
 * variance exceeds theta_var (eq. 5); candidates within 2^-GP_TIE_LOG2 of the largest variance
 * tie, and the first of them (ring by ring, spoke by spoke) that exceeds theta_var wins. Uses
 * the arena for its work (13,552 bytes for 64 training points) and gives it all back.
 *
 * Returns FW_OK with *out filled; FW_ERR_NOT_FOUND when no candidate qualifies in either
 * attempt (*out then describes the last attempt, attempt = 2); FW_ERR_INVALID_ARG for NULL
 * pointers (samples_xy_m may be NULL when n_samples == 0), steps out of range, a non-positive
 * radius, a negative theta_x, or radii beyond GP_MAX_RANGE_LENGTHS / 2 length scales;
 * FW_ERR_NUMERIC for a non-finite parameter, position or sample (and see gp_kernel_check);
 * FW_ERR_NO_MEMORY when more than GP_MAX_NEAR_POINTS samples lie within reach of x_k or the
 * arena is too small.
 */
int32_t gp_select_target_f32(const struct gp_select_config *cfg, struct arena *a, float xk_m,
			     float yk_m, const float *samples_xy_m, uint32_t n_samples,
			     struct gp_target *out);

/* A training candidate of the selection: a near sample and its squared distance to x_k. */
struct gp_train_slot {
	uint64_t d2;    /* Q48 */
	uint32_t index; /* into the near list */
};

/*
 * gp_select_target_f32 in slices: the samples within reach (COST_GP_NEAR, by samples), the
 * constants and spokes (COST_GP_SPOKES), then per attempt the training set (COST_GP_TRAIN, by
 * near samples), its factorization (as gp_fit_job), per candidate its placement and theta_x
 * test (COST_GP_CANDIDATE) and its bounded solve (COST_GP_VAR_ROWS, by rows), and the argmax
 * (COST_GP_ATTEMPT_END). Its arrays (near list, slots, candidates, spokes, the model) are in
 * the arena (as gp_select_target_f32), all given back when the job ends.
 */
struct gp_select_job {
	struct gp_select_config cfg; /* copy */
	struct gp_fixed fx;
	struct gp_model model;
	struct gp_factor_job factor;
	struct gp_query query;
	struct gp_target result;
	struct arena *arena;
	const float *samples_xy_m;
	uint32_t n_samples;
	float xk_m;
	float yk_m;
	float reach;              /* Q24: farther samples matter to neither attempt */
	uint64_t theta2;          /* theta_x^2, Q48 */
	uint64_t re2;             /* (attempt r_e)^2, Q48 */
	int64_t thr_q60;          /* theta_var / c */
	int64_t best_any;         /* largest variance of the attempt so far, Q60 */
	int64_t floor;            /* the candidate's solve stops below this */
	int32_t theta_q24;
	int32_t ring_r;           /* radius of the candidate's ring, Q24 */
	int32_t *near;            /* (dx, dy) of the samples within reach, Q24 */
	struct gp_train_slot *slots;
	int32_t *train_u;
	int64_t *cand_var;        /* per candidate: its variance, or INT64_MIN */
	int32_t *spokes;          /* (cos, sin) of each spoke, Q30 */
	uint32_t mark;            /* arena fill on entry */
	uint32_t model_mark;      /* arena fill before an attempt's model */
	uint32_t n_near;
	uint32_t n_train;
	uint32_t n_eligible;
	uint32_t attempt;
	uint32_t cand;            /* candidate under way */
	uint32_t phase;
	uint32_t pos;             /* samples scanned, near samples ranked */
	int32_t status;           /* FW_ERR_BUSY while running, then the result */
	int32_t region_q24[4];    /* candidates allowed: x_min, y_min, x_max, y_max rel. x_k, Q24 */
	uint32_t region_on;       /* 1: gp_select_job_region() restricted the candidates */
};

/*
 * Starts a selection (gp_select_target_f32's arguments but out). Returns FW_OK, or what
 * gp_select_target_f32 returns for NULL pointers, the configuration, the radii or an arena
 * too small for the near list; the steps return its other failures, with the arena as on
 * entry.
 */
int32_t gp_select_job_begin(struct gp_select_job *job, const struct gp_select_config *cfg,
			    struct arena *a, float xk_m, float yk_m, const float *samples_xy_m,
			    uint32_t n_samples);
/*
 * Restricts the candidates to the rectangle [x_min_m, x_max_m] x [y_min_m, y_max_m] (metres,
 * the samples' frame; edges included): a candidate outside it is not eligible, like one within
 * theta_x of a sample (e.g. the plate less a margin for the robot's body). Call after begin
 * and before the first step; without it every candidate is eligible. Returns FW_OK;
 * FW_ERR_INVALID_ARG for NULL, an empty rectangle or a job not just begun; FW_ERR_NUMERIC for
 * a non-finite bound.
 */
int32_t gp_select_job_region(struct gp_select_job *job, float x_min_m, float y_min_m,
			     float x_max_m, float y_max_m);
int32_t gp_select_job_step(struct gp_select_job *job, struct work_budget *budget);
/* FW_OK with *out filled, FW_ERR_NOT_FOUND with *out describing the last attempt (as
 * gp_select_target_f32); the step's failure (out untouched); FW_ERR_STATE while running. */
int32_t gp_select_job_finish(const struct gp_select_job *job, struct gp_target *out);

#endif /* SWARMFW_GP_H */
