/*
 * The estimation's store of samples (see swarmfw/mode_samples.h).
 */
#include "swarmfw/mode_samples.h"

#include <stddef.h>

#include "estimation/est_float.h"
#include "swarmfw/status.h"

int32_t mode_samples_init(struct mode_samples *s, uint32_t modes)
{
	if (s == NULL || modes == 0u || modes > BANDS_MAX) {
		return FW_ERR_INVALID_ARG;
	}
	s->count = 0u;
	s->modes = (uint8_t)modes;
	s->stride = (uint8_t)(2u + modes);
	s->capacity = (uint16_t)(MODE_SAMPLES_WORDS / s->stride);
	s->dropped = 0u;
	s->rescales = 0u;
	for (uint32_t m = 0; m < BANDS_MAX; m++) {
		s->exp[m] = MODE_SAMPLES_EXP_UNSET;
	}
	return FW_OK;
}

/* w / 2^k rounded half away from zero, k >= 1. */
static int32_t shift_round(int32_t w, uint32_t k)
{
	if (k >= 31u) {
		return 0;
	}
	const int32_t half = 1 << (k - 1u);
	return w >= 0 ? (w + half) >> k : -((-w + half) >> k);
}

/* Grows mode m's scale by k bits: every stored value of the mode shifted right. */
static void rescale(struct mode_samples *s, uint32_t m, uint32_t k)
{
	for (uint32_t i = 0; i < s->count; i++) {
		int16_t *w = &s->words[i * s->stride + 2u + m];
		if (*w != MODE_SAMPLES_NO_VALUE) {
			*w = (int16_t)shift_round(*w, k);
		}
	}
	s->exp[m] = (int8_t)(s->exp[m] + (int32_t)k);
	s->rescales++;
}

/* Values of magnitude 2^MODE_SAMPLES_VALUE_LOG2_MAX or more are no mode values (they are of
 * order 1: shapes against a reference at an antinode, or unit-norm vectors) but a corrupt or
 * forged sample; taken, one would grow its mode's scale and round every stored value to zero. */
static int values_ok(int8_t exp, const int16_t *mant, uint32_t modes)
{
	if (exp < -100 || exp > 100) {
		return 0;
	}
	for (uint32_t m = 0; m < modes; m++) {
		if (mant[m] == MODE_SAMPLES_NO_VALUE) {
			return 0;
		}
		uint32_t a = (uint32_t)(mant[m] < 0 ? -(int32_t)mant[m] : mant[m]);
		int32_t bits = 0;
		while (a != 0u) {
			bits++;
			a >>= 1;
		}
		if (bits > 0 && (int32_t)exp + bits > MODE_SAMPLES_VALUE_LOG2_MAX) {
			return 0;
		}
	}
	return 1;
}

/* Writes the values of sample i, growing the scales they need. */
static void put_values(struct mode_samples *s, uint32_t i, int8_t exp, const int16_t *mant)
{
	for (uint32_t m = 0; m < s->modes; m++) {
		int32_t w = mant[m];
		if (s->exp[m] == MODE_SAMPLES_EXP_UNSET) {
			s->exp[m] = exp;
		}
		int32_t d = (int32_t)exp - s->exp[m];
		if (d > 0) {
			/* the new value needs d more bits than the mode's scale leaves: grow it by
			 * as many as the value needs (at most d), then the value fits */
			uint32_t need = 0;
			const int64_t a = w < 0 ? -(int64_t)w : (int64_t)w;
			while (need < (uint32_t)d && a != 0 &&
			       ((uint32_t)d - need > 15u || (a << ((uint32_t)d - need)) > 32767)) {
				need++;
			}
			if (need > 0u) {
				rescale(s, m, need);
				d -= (int32_t)need;
			}
			/* a multiply, not a shift: w may be negative (then d <= 15 here) */
			w = a == 0 ? 0 : (int32_t)((int64_t)w * ((int64_t)1 << d));
		} else if (d < 0) {
			w = shift_round(w, (uint32_t)(-d));
		}
		w = w > 32767 ? 32767 : (w < -32767 ? -32767 : w);
		s->words[i * s->stride + 2u + m] = (int16_t)w;
	}
}

int32_t mode_samples_add(struct mode_samples *s, int16_t x_mm, int16_t y_mm, int8_t exp,
			 const int16_t *mant, uint32_t *index)
{
	if (s == NULL || s->stride == 0u || (mant != NULL && !values_ok(exp, mant, s->modes))) {
		return FW_ERR_INVALID_ARG;
	}
	if (s->count >= s->capacity) {
		s->dropped++;
		return FW_ERR_NO_MEMORY;
	}
	const uint32_t i = s->count;
	int16_t *w = &s->words[i * s->stride];
	w[0] = x_mm;
	w[1] = y_mm;
	for (uint32_t m = 0; m < s->modes; m++) {
		w[2u + m] = MODE_SAMPLES_NO_VALUE;
	}
	s->count++;
	if (mant != NULL) {
		put_values(s, i, exp, mant);
	}
	if (index != NULL) {
		*index = i;
	}
	return FW_OK;
}

int32_t mode_samples_set(struct mode_samples *s, uint32_t index, int8_t exp, const int16_t *mant)
{
	if (s == NULL || mant == NULL || index >= s->count || !values_ok(exp, mant, s->modes)) {
		return FW_ERR_INVALID_ARG;
	}
	put_values(s, index, exp, mant);
	return FW_OK;
}

int32_t mode_samples_get(const struct mode_samples *s, uint32_t index, int16_t *x_mm,
			 int16_t *y_mm, float *values)
{
	if (s == NULL || index >= s->count) {
		return FW_ERR_INVALID_ARG;
	}
	const int16_t *w = &s->words[index * s->stride];
	if (x_mm != NULL) {
		*x_mm = w[0];
	}
	if (y_mm != NULL) {
		*y_mm = w[1];
	}
	if (w[2] == MODE_SAMPLES_NO_VALUE) {
		return FW_ERR_NOT_FOUND;
	}
	if (values != NULL) {
		for (uint32_t m = 0; m < s->modes; m++) {
			values[m] = est_ldexpf((float)w[2u + m], s->exp[m]);
		}
	}
	return FW_OK;
}

int32_t mode_samples_find(const struct mode_samples *s, int16_t x_mm, int16_t y_mm,
			  uint32_t tolerance_mm, uint32_t *index)
{
	if (s == NULL || index == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	for (uint32_t i = 0; i < s->count; i++) {
		const int16_t *w = &s->words[i * s->stride];
		const int32_t dx = (int32_t)w[0] - x_mm;
		const int32_t dy = (int32_t)w[1] - y_mm;
		if ((uint32_t)(dx < 0 ? -dx : dx) <= tolerance_mm &&
		    (uint32_t)(dy < 0 ? -dy : dy) <= tolerance_mm) {
			*index = i;
			return FW_OK;
		}
	}
	return FW_ERR_NOT_FOUND;
}
