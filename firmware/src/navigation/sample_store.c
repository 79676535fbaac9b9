/* The explore mission's store of sample positions (see swarmfw/sample_store.h). */
#include "swarmfw/sample_store.h"

#include <stdbool.h>
#include <stddef.h>

#include "swarmfw/status.h"

void sample_store_init(struct sample_store *s)
{
	if (s != NULL) {
		s->count = 0u;
		s->dropped = 0u;
	}
}

static uint64_t dist2_mm2(int32_t ax, int32_t ay, int32_t bx, int32_t by)
{
	const int64_t dx = (int64_t)ax - bx;
	const int64_t dy = (int64_t)ay - by;
	return (uint64_t)(dx * dx) + (uint64_t)(dy * dy);
}

int32_t sample_store_add(struct sample_store *s, int16_t x_mm, int16_t y_mm, int16_t here_x_mm,
			 int16_t here_y_mm)
{
	if (s == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (s->count < FW_SAMPLE_STORE_CAPACITY) {
		s->xy_mm[s->count][0] = x_mm;
		s->xy_mm[s->count][1] = y_mm;
		s->count++;
		return FW_OK;
	}
	/* Full: the farthest from the robot goes (the first of equals), the new one included. */
	uint64_t far = dist2_mm2(x_mm, y_mm, here_x_mm, here_y_mm);
	uint32_t slot = FW_SAMPLE_STORE_CAPACITY;
	for (uint32_t i = 0; i < s->count; i++) {
		const uint64_t d2 = dist2_mm2(s->xy_mm[i][0], s->xy_mm[i][1], here_x_mm, here_y_mm);
		if (d2 > far) {
			far = d2;
			slot = i;
		}
	}
	if (slot < FW_SAMPLE_STORE_CAPACITY) {
		s->xy_mm[slot][0] = x_mm;
		s->xy_mm[slot][1] = y_mm;
	}
	s->dropped++;
	return FW_ERR_OVERFLOW;
}

static void charge(struct work_budget *w, uint32_t cycles)
{
	if (w != NULL) {
		work_charge(w, cycles);
	}
}

/*
 * The k-th smallest (1-based, 1 <= k <= n) of keys[0..n-1], by a most-significant-digit radix
 * selection: four passes of 8 bits, each counting only the keys that share the digits found so
 * far. `hist` has 256 entries.
 */
static uint32_t kth_smallest(const uint32_t *keys, uint32_t n, uint32_t k, uint32_t *hist,
			     struct work_budget *w)
{
	uint32_t prefix = 0u;
	uint32_t mask = 0u;

	for (int32_t shift = 24; shift >= 0; shift -= 8) {
		for (uint32_t b = 0; b < 256u; b++) {
			hist[b] = 0u;
		}
		for (uint32_t i = 0; i < n; i++) {
			if ((keys[i] & mask) == prefix) {
				hist[(keys[i] >> shift) & 0xFFu]++;
			}
		}
		uint32_t b = 0u;
		while (hist[b] < k) {
			k -= hist[b];
			b++;
		}
		prefix |= b << shift;
		mask |= 0xFFu << shift;
		charge(w, n * SAMPLE_STORE_SELECT_CYCLES + 2u * 256u * SAMPLE_STORE_BUCKET_CYCLES);
	}
	return prefix;
}

/* The squared distance of position i from (x_mm, y_mm), UINT32_MAX outside the square. */
static uint32_t near_key(const struct sample_store *s, uint32_t i, int32_t x_mm, int32_t y_mm,
			 int32_t reach_mm)
{
	const int32_t dx = (int32_t)s->xy_mm[i][0] - x_mm;
	const int32_t dy = (int32_t)s->xy_mm[i][1] - y_mm;

	if (dx < reach_mm && dx > -reach_mm && dy < reach_mm && dy > -reach_mm) {
		return (uint32_t)(dx * dx) + (uint32_t)(dy * dy); /* < 2 * 32767^2 < 2^32 - 1 */
	}
	return UINT32_MAX;
}

static bool near_args_ok(const struct sample_store *s, int32_t reach_mm, uint32_t max)
{
	return s != NULL && max != 0u && reach_mm >= 1 && reach_mm <= INT16_MAX;
}

int32_t sample_store_near_bound(const struct sample_store *s, struct arena *a, int32_t x_mm,
				int32_t y_mm, int32_t reach_mm, uint32_t max, uint32_t *bound,
				struct work_budget *budget)
{
	uint32_t mark = 0u;
	void *p = NULL;

	if (!near_args_ok(s, reach_mm, max) || a == NULL || bound == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*bound = UINT32_MAX;
	(void)arena_mark(a, &mark);
	int32_t rc = arena_alloc(a, (s->count + 256u) * (uint32_t)sizeof(uint32_t), 4u, &p);
	if (rc != FW_OK) {
		return rc;
	}
	uint32_t *key = (uint32_t *)p;
	uint32_t *hist = key + s->count;
	uint32_t inside = 0u;
	for (uint32_t i = 0; i < s->count; i++) {
		key[i] = near_key(s, i, x_mm, y_mm, reach_mm);
		inside += key[i] != UINT32_MAX ? 1u : 0u;
	}
	charge(budget, s->count * SAMPLE_STORE_SCAN_CYCLES);
	if (inside > max) {
		*bound = kth_smallest(key, s->count, max + 1u, hist, budget);
	}
	(void)arena_release(a, mark);
	return FW_OK;
}

int32_t sample_store_near_copy(const struct sample_store *s, int32_t x_mm, int32_t y_mm,
			       int32_t reach_mm, uint32_t bound, uint32_t max, float *out_xy_m,
			       uint32_t *n, struct work_budget *budget)
{
	if (!near_args_ok(s, reach_mm, max) || out_xy_m == NULL || n == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*n = 0u;
	for (uint32_t i = 0; i < s->count; i++) {
		const uint32_t key = near_key(s, i, x_mm, y_mm, reach_mm);
		if (key == UINT32_MAX || key >= bound) {
			continue;
		}
		if (*n == max) {
			*n = 0u;
			return FW_ERR_INVALID_ARG;
		}
		out_xy_m[2u * *n] = (float)s->xy_mm[i][0] * 0.001f;
		out_xy_m[2u * *n + 1u] = (float)s->xy_mm[i][1] * 0.001f;
		(*n)++;
	}
	charge(budget, s->count * SAMPLE_STORE_SCAN_CYCLES + *n * SAMPLE_STORE_COPY_CYCLES);
	return FW_OK;
}
