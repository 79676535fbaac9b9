/*
 * The on-board damage map (paper §IV-E, Algorithm 1 lines 25-30; docs/estimation.md §5): from
 * the samples a robot holds to one bit per cell, "damaged" or not, in RAM the SAMD21 has.
 *
 * 1. Prepare: each mode's values and the intact prior at the same positions (the calibration
 *    table, swarmfw/prior_table.h) are made unit norm over the samples that have values, the
 *    estimate's sign aligned with the prior's, and the store's values replaced by their
 *    difference d = phi - phi_prior (int16 with a new scale per mode). The GP mean and the
 *    second difference are linear, so the curvature of GP(d) is the curvature change the paper
 *    compares: one solve per mode instead of two (docs/estimation.md §2).
 * 2. Tiles. The cells (the plate's FE elements) are cut into tiles of tile_cells x tile_cells.
 *    Each tile takes the samples whose distance outside the tile's rectangle is at most
 *    tile_reach_um along both axes, the nearest tile_points of them (distance to the rectangle,
 *    then to its centre, then store order: host/estimation/tiled.py's rule), fits one GP per
 *    mode to d (swarmfw/tile_gp.h), evaluates its mean on the tile's cell centres and one ring
 *    of ghost centres, and takes the curvature of every cell of the tile from that grid alone
 *    (central second differences: no second difference mixes two GPs, so there are no seams).
 * 3. D = sum_m w_m c(kxx_m, kyy_m, kxy_m) per cell, with w the table's energy weights and c the
 *    combination (DAMAGE_COMBINE_SUM: |kxx| + |kyy|; X, Y, LAPLACIAN |kxx + kyy|, FROBENIUS).
 * 4. The z-score needs the whole map's mean and deviation, and the map does not fit in RAM
 *    (10,000 cells): pass 1 runs every tile and sums D and D^2; pass 2 runs every tile again
 *    (the same integer arithmetic gives the same D, bit for bit) and sets the bit of each cell
 *    with D > mean + theta_z std (z > theta_z) in the flags bitmap: bit (j cells_x + i) % 8 of
 *    byte (j cells_x + i) / 8, i along x: MSG_TYPE_DETECTION_MAP's layout.
 *
 * Arithmetic: the GP in Q62 (tile_gp.h); curvature from the mean's exact int64 second
 * differences, then float32 (D, its sums in compensated float32, the threshold). No float64.
 *
 * Memory: the tile GP in the arena (at most tgp_arena_bytes(tile_points, r): 10,112 B for 64
 * points at the default r = 0.2, 16,148 B for 60 at the paper's); the caller's flags ((cells +
 * 7) / 8 bytes), D of one tile (tile_cells^2 floats) and the training indices (tile_points
 * uint16): 1,250 + 400 + 128 bytes for the paper's plate.
 *
 * The job works in slices: COST_DAMAGE_NORM and COST_DAMAGE_DIFF by samples (each with its
 * prior evaluation), COST_DAMAGE_SCALE by modes (norms, then scales), COST_DAMAGE_TILE_BEGIN by the tile's cells, COST_DAMAGE_SELECT by samples
 * scanned (inner: slots shifted), the tile GP's kinds, COST_DAMAGE_CURVATURE and
 * COST_DAMAGE_SUMS (pass 1) or COST_DAMAGE_FLAGS (pass 2) by cells, COST_DAMAGE_THRESHOLD once.
 */
#ifndef SWARMFW_DAMAGE_MAP_H
#define SWARMFW_DAMAGE_MAP_H

#include <stdint.h>

#include "swarmfw/arena.h"
#include "swarmfw/config.h"
#include "swarmfw/hal.h"
#include "swarmfw/mode_samples.h"
#include "swarmfw/prior_table.h"
#include "swarmfw/tile_gp.h"
#include "swarmfw/work.h"

enum damage_combine {
	DAMAGE_COMBINE_SUM = 0,       /* |d kxx| + |d kyy| (the default) */
	DAMAGE_COMBINE_X = 1,         /* |d kxx| */
	DAMAGE_COMBINE_Y = 2,         /* |d kyy| */
	DAMAGE_COMBINE_LAPLACIAN = 3, /* |d kxx + d kyy| */
	DAMAGE_COMBINE_FROBENIUS = 4, /* sqrt(d kxx^2 + d kyy^2 + 2 d kxy^2) */
	DAMAGE_COMBINE_COUNT = 5,
};

/* Tile side in cells at most (its grid with the ghost ring: TGP_GRID_MAX). */
#define DAMAGE_TILE_CELLS_MAX 20 /* TGP_GRID_MAX - 2 */
/* Samples the estimation needs at least: fewer leave the map empty (DAMAGE_FLAG_FEW_SAMPLES). */
#define DAMAGE_SAMPLES_MIN 3

struct damage_config {
	uint32_t modes;                 /* M: the store's and the table's */
	uint32_t length_um[BANDS_MAX];  /* l of each mode (the paper's Table I l, halved) */
	float noise_ratio[BANDS_MAX];   /* sigma_n / sigma_v of each mode */
	uint32_t combine;               /* enum damage_combine */
	float theta_z;                  /* flag cells with z > theta_z (the paper: 2), > 0 */
	uint32_t tile_cells;            /* 1..DAMAGE_TILE_CELLS_MAX */
	uint32_t tile_reach_um;         /* training points up to this far outside a tile */
	uint32_t tile_points;           /* at most this many per tile, 1..TGP_POINTS_MAX (and no
					 * more than a Q62 mode takes, TGP_POINTS_MAX_Q62) */
};

/* FW_OK or FW_ERR_CONFIG (*bad_field, if not NULL, names the field). */
int32_t damage_config_check(const struct damage_config *cfg, const char **bad_field);

/* What the map came from and came to. */
struct damage_stats {
	uint32_t samples;       /* samples with values, used */
	uint32_t tiles;         /* per pass */
	uint32_t points_min;    /* training points of a tile, smallest and largest */
	uint32_t points_max;
	uint32_t capped;        /* tiles that had more candidates than tile_points */
	int32_t sign[BANDS_MAX]; /* +1 / -1: the estimate's sign against the prior */
	float mean_d;           /* of D over the cells */
	float std_d;
	float threshold;        /* mean_d + theta_z std_d */
	float max_d;
	uint32_t cells;
	uint32_t cells_flagged;
	uint32_t passes_done;   /* 0..2 */
};

/* The job's state between steps: treat as opaque. */
struct damage_job {
	struct damage_config cfg;
	struct mode_samples *samples;
	const struct prior_table *table;
	const struct hal *hal;
	struct arena *arena;
	uint8_t *flags;
	float *d_tile;
	uint16_t *train;
	uint64_t *keys;           /* the selection's sort keys (arena, while selecting) */
	struct tgp_job gp;
	struct damage_stats stats;
	uint32_t phase;
	uint32_t pass;            /* 1, 2 */
	uint32_t pos;             /* samples or cells done in the phase */
	uint32_t tile;            /* tile under way (row-major: along x first) */
	uint32_t mode;            /* mode under way in the tile */
	uint32_t n_train;
	uint32_t n_candidates;
	uint32_t tiles_x;
	uint32_t tiles_y;
	uint32_t i0, i1, j0, j1;  /* the tile's cells, half-open */
	uint32_t mark;            /* arena fill on entry */
	int32_t box_um[4];        /* the tile's rectangle x0, x1, y0, y1 */
	int32_t grid_x_um[TGP_GRID_MAX];
	int32_t grid_y_um[TGP_GRID_MAX];
	float weight[BANDS_MAX];  /* w_m, summing to 1 */
	float cell_x_um;          /* cell size */
	float cell_y_um;
	int64_t sum_phi2[BANDS_MAX];  /* prepare, exact: sum of word^2, of word prior, of prior^2 */
	int64_t sum_phi_prior[BANDS_MAX];
	uint64_t sum_prior2[BANDS_MAX]; /* prior in Q12 word units: < 2^55 each, 341 < 2^9 samples */
	int32_t d_exp[BANDS_MAX];     /* the differences' scale: d = word 2^d_exp */
	float scale_phi[BANDS_MAX];   /* prepare: word -> unit norm, signed */
	float scale_prior[BANDS_MAX]; /* prior Q12 -> unit norm */
	float d_max[BANDS_MAX];       /* the largest |d| of each mode */
	float sum_d;              /* pass 1: compensated sums */
	float sum_d_c;
	float sum_d2;
	float sum_d2_c;
	float *d_out;             /* tests: D of every cell, [i cells_y + j], written by pass 1 */
	int32_t status;
};

/*
 * Starts the map of `samples` (their values are replaced by the differences: the store serves
 * the estimation once) with the checked table `table` (read through `hal`), into `flags`
 * (flags_bytes >= (cells_x cells_y + 7) / 8; cleared by the job), with d_tile (tile_cells^2
 * floats) and train (tile_points uint16) as scratch. All must stay put until the job is done.
 * Returns FW_OK; FW_ERR_INVALID_ARG for NULL pointers, a table of another mode count than the
 * store, or flags too small; FW_ERR_CONFIG for a configuration damage_config_check refuses.
 */
int32_t damage_job_begin(struct damage_job *job, const struct damage_config *cfg,
			 struct mode_samples *samples, const struct prior_table *table,
			 const struct hal *hal, struct arena *a, uint8_t *flags, uint32_t flags_bytes,
			 float *d_tile, uint16_t *train);

/*
 * Works while the budget affords the next slice. FW_ERR_BUSY, FW_OK (the map is done),
 * FW_ERR_NOT_FOUND (fewer than DAMAGE_SAMPLES_MIN samples with values: the map stays empty),
 * a storage read's failure, a tile GP's failure (FW_ERR_NUMERIC, FW_ERR_NO_MEMORY),
 * FW_ERR_STATE (never begun). On failure the arena is given back.
 */
int32_t damage_job_step(struct damage_job *job, struct work_budget *budget);

/* *stats of the map (also while it runs, and after a failure: what was done). FW_OK, or
 * FW_ERR_STATE while running, or the job's failure. */
int32_t damage_job_finish(const struct damage_job *job, struct damage_stats *stats);

/* Tests: pass 1 also writes D of every cell to d[i cells_y + j] (count = cells_x cells_y
 * floats). Call after begin, before the first step. FW_ERR_INVALID_ARG for a wrong count. */
int32_t damage_job_d_out(struct damage_job *job, float *d, uint32_t count);

#endif /* SWARMFW_DAMAGE_MAP_H */
