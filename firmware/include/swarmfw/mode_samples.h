/*
 * The samples a robot holds for the estimation: its own and the ones it heard, each a position
 * and one value per mode (docs/estimation.md §5.2: 8 bytes per sample for the paper's two
 * modes).
 *
 * Per sample 2 + M int16 words: x and y in millimetres (as MSG_TYPE_SAMPLE carries them), then
 * the M mode values as int16 with one scale per mode for the whole store: value = word
 * 2^exp[m]. A value arriving with a larger exponent than its mode's grows the mode's scale:
 * every stored word of that mode is shifted right (rounded) once, so all stay comparable; a
 * smaller one is rounded into the mode's scale (the largest values set it, the study's int16
 * with one scale per mode keeps 99.97 % of cells, docs/estimation.md §4.7). A sample whose
 * values are not known (its reference record never came) keeps its position, for the
 * exploration, and MODE_SAMPLES_NO_VALUE as its values: the estimation skips it.
 *
 * Capacity: MODE_SAMPLES_WORDS words, (2 + M) per sample: 256 samples with two modes.
 */
#ifndef SWARMFW_MODE_SAMPLES_H
#define SWARMFW_MODE_SAMPLES_H

#include <stdint.h>

#include "swarmfw/config.h"

#define MODE_SAMPLES_WORDS 1024
#define MODE_SAMPLES_NO_VALUE (-32768)
/* A mode whose scale no value has set yet. */
#define MODE_SAMPLES_EXP_UNSET (-128)
/* Mode values are below 2^this in magnitude (mode_samples_add and _set refuse others). */
#define MODE_SAMPLES_VALUE_LOG2_MAX 10

struct mode_samples {
	uint16_t count;    /* samples held */
	uint16_t capacity; /* MODE_SAMPLES_WORDS / (2 + modes) */
	uint8_t modes;     /* M */
	uint8_t stride;    /* 2 + M */
	int8_t exp[BANDS_MAX];
	uint32_t dropped;  /* samples refused: the store was full */
	uint32_t rescales; /* scale growths */
	int16_t words[MODE_SAMPLES_WORDS];
};

/* An empty store for `modes` values per sample. FW_ERR_INVALID_ARG for NULL or modes out of
 * 1..BANDS_MAX. */
int32_t mode_samples_init(struct mode_samples *s, uint32_t modes);

/*
 * Adds a sample at (x_mm, y_mm) with values mant[m] 2^exp (mant NULL: values not known yet).
 * *index (may be NULL) gets its index. Returns FW_OK; FW_ERR_INVALID_ARG for NULL `s`, a
 * mantissa equal to MODE_SAMPLES_NO_VALUE or an exponent outside -100..100; FW_ERR_NO_MEMORY
 * when the store is full (counted in `dropped`).
 */
int32_t mode_samples_add(struct mode_samples *s, int16_t x_mm, int16_t y_mm, int8_t exp,
			 const int16_t *mant, uint32_t *index);

/* Sets the values of sample `index` (one added without them). FW_ERR_INVALID_ARG as
 * mode_samples_add, or for an index past the end. */
int32_t mode_samples_set(struct mode_samples *s, uint32_t index, int8_t exp, const int16_t *mant);

/* Sample `index`: its position and (values may be NULL) its values as floats (NaN-free: a
 * sample without values gives FW_ERR_NOT_FOUND and leaves values untouched). */
int32_t mode_samples_get(const struct mode_samples *s, uint32_t index, int16_t *x_mm,
			 int16_t *y_mm, float *values);

/* The index of a sample within `tolerance_mm` (Chebyshev) of (x_mm, y_mm), the first one;
 * FW_ERR_NOT_FOUND when none is. */
int32_t mode_samples_find(const struct mode_samples *s, int16_t x_mm, int16_t y_mm,
			  uint32_t tolerance_mm, uint32_t *index);

#endif /* SWARMFW_MODE_SAMPLES_H */
