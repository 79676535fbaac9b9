/*
 * The sample positions an exploring robot knows: its own and the ones it heard from the swarm
 * (paper Algorithm 1, S <- S u {(x_k, A_k)}: the positions are what the GP target selection
 * needs). Bounded: FW_SAMPLE_STORE_CAPACITY positions of int16 millimetres (+-32 m).
 *
 * When the store is full, a new position takes the place of the stored one farthest from the
 * robot (the one least likely to matter to its next selections, which look at most
 * 2 max(r_e, r_t + theta_x) around it); when the new one is itself the farthest, it is the one
 * dropped. Either way one position is lost and counted. Positions keep their insertion order
 * otherwise; a replaced position's slot takes the new one.
 *
 * For a selection the store hands out the positions near a point as float metres
 * (sample_store_near_f32): those within a square of half side `reach` around it, and when more
 * than `max` are, only those within the largest radius that keeps at most `max` of them.
 */
#ifndef SWARMFW_SAMPLE_STORE_H
#define SWARMFW_SAMPLE_STORE_H

#include <stdint.h>

#include "swarmfw/arena.h"
#include "swarmfw/config.h"
#include "swarmfw/work.h"

struct sample_store {
	uint32_t count;    /* positions held */
	uint32_t dropped;  /* positions lost because the store was full */
	int16_t xy_mm[FW_SAMPLE_STORE_CAPACITY][2];
};

/* Cycles charged by sample_store_near_f32: per position scanned (two subtractions, compares,
 * two multiplies), per position and pass of the radix selection when more than `max` are near,
 * per bucket of a pass, and per position handed out (two int-to-float conversions in software
 * floating point). Estimates of the loops, not measured on the target. */
#define SAMPLE_STORE_SCAN_CYCLES 40u
#define SAMPLE_STORE_SELECT_CYCLES 14u
#define SAMPLE_STORE_BUCKET_CYCLES 6u
#define SAMPLE_STORE_COPY_CYCLES 120u

/* An empty store. */
void sample_store_init(struct sample_store *s);

/*
 * Adds (x_mm, y_mm); the robot stands at (here_x_mm, here_y_mm) (the rule when full). Returns
 * FW_OK when it was added to a store with room, FW_ERR_OVERFLOW when the store was full (one
 * position was lost: the farthest stored one, or this one), FW_ERR_INVALID_ARG for NULL.
 */
int32_t sample_store_add(struct sample_store *s, int16_t x_mm, int16_t y_mm, int16_t here_x_mm,
			 int16_t here_y_mm);

/*
 * Positions near (x_mm, y_mm), for a selection there, in two calls that each fit one step's
 * budget (512 positions: about 61,000 and 51,000 cycles at most).
 *
 * sample_store_near_bound: *bound gets the squared distance (mm^2) below which positions are
 * handed out: UINT32_MAX when at most `max` lie in the square |dx| < reach_mm, |dy| < reach_mm,
 * else the (max + 1)-th smallest squared distance among them (positions at equal distance are
 * all in or all out, so fewer than `max` may come out). Takes 4 (count + 256) bytes of `a`
 * while it works and gives them back. Returns FW_OK; FW_ERR_INVALID_ARG for NULL pointers,
 * max 0 or reach_mm outside 1..32767; FW_ERR_NO_MEMORY when the arena is too small.
 *
 * sample_store_near_copy: the positions in that square whose squared distance is below
 * `bound`, in store order, into out_xy_m[2j], out_xy_m[2j + 1] (metres), j < *n <= max (room
 * for `max`). Returns FW_OK, or FW_ERR_INVALID_ARG for NULL pointers, max 0, a reach_mm out
 * of range, or more than `max` positions (a bound not made for this max).
 *
 * Both charge their SAMPLE_STORE_*_CYCLES to `budget` (may be NULL).
 */
int32_t sample_store_near_bound(const struct sample_store *s, struct arena *a, int32_t x_mm,
				int32_t y_mm, int32_t reach_mm, uint32_t max, uint32_t *bound,
				struct work_budget *budget);
int32_t sample_store_near_copy(const struct sample_store *s, int32_t x_mm, int32_t y_mm,
			       int32_t reach_mm, uint32_t bound, uint32_t max, float *out_xy_m,
			       uint32_t *n, struct work_budget *budget);

#endif /* SWARMFW_SAMPLE_STORE_H */
