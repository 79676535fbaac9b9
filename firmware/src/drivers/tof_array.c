/*
 * Three VL53L0X: XSHUT boot sequence, address assignment, initialisation, ranging served by
 * the GPIO1 interrupts with a polling fallback, ranging on and off, readings.
 * See swarmfw/tof_array.h.
 */
#include "swarmfw/tof_array.h"

#include <stddef.h>

#include "swarmfw/status.h"

void tof_array_config_default(struct tof_array_config *cfg)
{
	if (cfg == NULL) {
		return;
	}
	*cfg = (struct tof_array_config){
		.addr7 = {0x2A, 0x2B, 0x2C},
		.profile = VL53L0X_PROFILE_DEFAULT,
		.timing_budget_us = 0u,
		.reset_hold_us = 1000u,
		.result_timeout_us = 100000u,
		.stale_after_us = 100000u,
	};
}

static bool address_usable(uint8_t addr7)
{
	/* 0x08..0x77: not an I2C reserved address; 0x29 is where every sensor boots. */
	return addr7 >= 0x08u && addr7 <= 0x77u && addr7 != VL53L0X_ADDR_DEFAULT;
}

/* Validates `cfg`; the profile's parameters with the configured budget in *profile. */
static int32_t config_check(const struct tof_array_config *cfg, struct vl53l0x_profile_params *profile)
{
	for (uint32_t i = 0; i < TOF_ARRAY_COUNT; i++) {
		if (!address_usable(cfg->addr7[i])) {
			return FW_ERR_CONFIG;
		}
		for (uint32_t j = 0; j < i; j++) {
			if (cfg->addr7[i] == cfg->addr7[j]) {
				return FW_ERR_CONFIG;
			}
		}
	}
	if (vl53l0x_profile_get(cfg->profile, profile) != FW_OK) {
		return FW_ERR_CONFIG;
	}
	if (cfg->timing_budget_us != 0u) {
		profile->budget_us = cfg->timing_budget_us;
	}
	uint32_t budget = profile->budget_us;
	bool ok = budget >= VL53L0X_TIMING_BUDGET_MIN_US && cfg->reset_hold_us >= 1u &&
		  cfg->result_timeout_us > budget && cfg->stale_after_us > budget;
	return ok ? FW_OK : FW_ERR_CONFIG;
}

int32_t tof_array_init(struct tof_array *arr, const struct hal *hal, const struct tof_array_config *cfg)
{
	struct vl53l0x_profile_params profile;

	if (arr == NULL || hal == NULL || cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t rc = config_check(cfg, &profile);
	if (rc != FW_OK) {
		return rc;
	}
	*arr = (struct tof_array){.hal = hal, .cfg = *cfg, .profile = profile, .state = TOF_ARRAY_STATE_OFF,
				  .ranging_on = 1u};
	for (uint8_t i = 0; i < TOF_ARRAY_COUNT; i++) {
		rc = vl53l0x_init(&arr->sensor[i].dev, hal, i, VL53L0X_ADDR_DEFAULT);
		if (rc != FW_OK) {
			return rc;
		}
		arr->sensor[i].reading.status = TOF_READING_NONE;
		arr->sensor[i].reading.range_status = VL53L0X_RANGE_NONE;
	}
	return FW_OK;
}

int32_t tof_array_irq(struct tof_array *arr, uint8_t index, uint64_t now_us)
{
	if (arr == NULL || index >= TOF_ARRAY_COUNT) {
		return FW_ERR_INVALID_ARG;
	}
	/* The ISR is the only writer of these two; poll compares irq_count with what it served. */
	arr->sensor[index].irq_count++;
	arr->sensor[index].irq_time_us = (uint32_t)now_us;
	return FW_OK;
}

int32_t tof_array_ranging_set(struct tof_array *arr, bool on)
{
	if (arr == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	arr->ranging_on = on ? 1u : 0u;
	return FW_OK;
}

/* ---- pins and lines ---------------------------------------------------------------------------- */

static uint8_t xshut_pin(uint32_t index)
{
	return (uint8_t)(HAL_PIN_TOF0_XSHUT + index);
}

static int32_t xshut_write(struct tof_array *arr, uint32_t index, bool level)
{
	int32_t rc = hal_gpio_write(arr->hal, xshut_pin(index), level);
	if (rc != FW_OK) {
		(void)hal_logf(arr->hal, HAL_LOG_ERROR, "tof_array: XSHUT %u write failed (%d)", index, rc);
	}
	return rc;
}

/* GPIO1 of sensor `index` on or off at the HAL. A line that cannot be enabled leaves the sensor
 * served by polling. */
static void line_enable(struct tof_array *arr, uint32_t index, bool on)
{
	struct tof_sensor *s = &arr->sensor[index];

	int32_t rc = hal_irq_line_enable(arr->hal, (uint8_t)(HAL_IRQ_TOF0 + index), on);
	s->irq_enabled = (rc == FW_OK && on) ? 1u : 0u;
	if (rc != FW_OK && on) {
		(void)hal_logf(arr->hal, HAL_LOG_WARNING, "vl53l0x[%u]@0x%02x: GPIO1 line not enabled (%d), polling",
			       index, (uint32_t)s->dev.bus.addr7, rc);
	}
}

static void sensor_fault(struct tof_array *arr, uint32_t index, int32_t rc)
{
	struct tof_sensor *s = &arr->sensor[index];

	s->state = TOF_SENSOR_FAULT;
	s->fault = rc;
	s->reading.valid = 0u;
	s->reading.status = TOF_READING_FAULT;
	s->reading.fault = rc;
	(void)hal_logf(arr->hal, HAL_LOG_ERROR, "vl53l0x[%u]@0x%02x: fault (%d), held in reset", index,
		       (uint32_t)s->dev.bus.addr7, rc);
	line_enable(arr, index, false);
	/* Held in reset: it cannot answer at 0x29 while the next sensor boots. */
	(void)xshut_write(arr, index, false);
}

/* ---- boot: reset all, then one sensor after the other to its address ----------------------------- */

static int32_t boot_release(struct tof_array *arr, uint64_t now_us)
{
	int32_t rc = xshut_write(arr, arr->boot_index, true);
	if (rc != FW_OK) {
		return rc;
	}
	arr->state = TOF_ARRAY_STATE_BOOTING;
	arr->wake_us = now_us + VL53L0X_BOOT_US;
	return FW_OK;
}

static int32_t boot_reset(struct tof_array *arr, uint64_t now_us)
{
	for (uint32_t i = 0; i < TOF_ARRAY_COUNT; i++) {
		line_enable(arr, i, false);
		int32_t rc = xshut_write(arr, i, false);
		if (rc != FW_OK) {
			return rc;
		}
	}
	arr->state = TOF_ARRAY_STATE_RESET;
	arr->wake_us = now_us + arr->cfg.reset_hold_us;
	return FW_OK;
}

/* The sensor released last has booted: its ID, its address, then its initialisation starts and
 * the next sensor is released (it can no longer collide at 0x29). */
static int32_t boot_next(struct tof_array *arr, uint64_t now_us)
{
	uint32_t index = arr->boot_index;
	struct tof_sensor *s = &arr->sensor[index];

	int32_t rc = vl53l0x_id_check(&s->dev);
	if (rc == FW_OK) {
		rc = vl53l0x_address_set(&s->dev, arr->cfg.addr7[index]);
	}
	if (rc == FW_OK) {
		rc = vl53l0x_init_begin(&s->dev, &arr->profile);
	}
	if (rc == FW_OK) {
		s->state = TOF_SENSOR_INIT;
		s->wake_us = now_us;
	} else {
		sensor_fault(arr, index, rc);
	}
	arr->boot_index++;
	if (arr->boot_index < TOF_ARRAY_COUNT) {
		return boot_release(arr, now_us);
	}
	arr->state = TOF_ARRAY_STATE_RUNNING;
	return FW_OK;
}

static int32_t boot_advance(struct tof_array *arr, uint64_t now_us)
{
	switch (arr->state) {
	case TOF_ARRAY_STATE_OFF:
		return boot_reset(arr, now_us);
	case TOF_ARRAY_STATE_RESET:
		if (now_us < arr->wake_us) {
			return FW_OK;
		}
		arr->boot_index = 0;
		return boot_release(arr, now_us);
	case TOF_ARRAY_STATE_BOOTING:
		return now_us < arr->wake_us ? FW_OK : boot_next(arr, now_us);
	default:
		return FW_OK;
	}
}

/* ---- serving a sensor ---------------------------------------------------------------------------- */

static uint64_t fallback_us(const struct tof_sensor *s)
{
	return s->due_us + (s->irq_enabled != 0u ? TOF_ARRAY_IRQ_GRACE_US : 0u);
}

static int32_t sensor_start(struct tof_array *arr, uint32_t index, uint64_t now_us)
{
	struct tof_sensor *s = &arr->sensor[index];

	int32_t rc = vl53l0x_start_continuous(&s->dev);
	if (rc != FW_OK) {
		return rc;
	}
	s->state = TOF_SENSOR_RANGING;
	s->due_us = now_us + s->dev.budget_us;
	s->last_result_us = now_us;
	s->restarts = 0u;
	s->irq_seen = s->irq_count; /* what fired before this start is not this ranging's */
	s->wake_us = fallback_us(s);
	(void)hal_logf(arr->hal, HAL_LOG_INFO, "vl53l0x[%u]@0x%02x: ranging, budget %u us", index,
		       (uint32_t)s->dev.bus.addr7, s->dev.budget_us);
	return FW_OK;
}

static int32_t sensor_init_run(struct tof_array *arr, uint32_t index, uint64_t now_us)
{
	struct tof_sensor *s = &arr->sensor[index];
	uint64_t wake = now_us;

	if (now_us < s->wake_us) {
		return FW_OK;
	}
	int32_t rc = vl53l0x_init_step(&s->dev, now_us, &wake);
	if (rc == FW_ERR_BUSY) {
		s->wake_us = wake;
		return FW_OK;
	}
	if (rc != FW_OK) {
		return rc;
	}
	line_enable(arr, index, true);
	s->state = TOF_SENSOR_IDLE; /* started by a later poll if ranging is on */
	s->wake_us = HAL_WAKE_NEVER;
	return FW_OK;
}

static uint8_t reading_status(const struct vl53l0x_result *r)
{
	switch (r->range_status) {
	case VL53L0X_RANGE_VALID:
		return TOF_READING_VALID;
	case VL53L0X_RANGE_SIGNAL_FAIL:
	case VL53L0X_RANGE_PHASE_FAIL:
		return TOF_READING_OUT_OF_RANGE;
	case VL53L0X_RANGE_MIN_RANGE_FAIL:
		return TOF_READING_TOO_NEAR;
	default:
		return TOF_READING_INVALID;
	}
}

static int32_t sensor_read(struct tof_sensor *s, uint64_t now_us)
{
	struct vl53l0x_result result;

	int32_t rc = vl53l0x_result_read(&s->dev, &result);
	if (rc != FW_OK) {
		return rc;
	}
	s->reading.range_mm = result.range_mm;
	s->reading.device_status = result.device_status;
	s->reading.range_status = result.range_status;
	s->reading.sigma_mm_q8 = result.sigma_mm_q8;
	s->reading.status = reading_status(&result);
	s->reading.valid = result.valid ? 1u : 0u;
	s->reading.time_us = now_us;
	s->reading.count++;
	s->last_result_us = now_us;
	s->restarts = 0u;
	/* Back-to-back measurements follow each other every budget: stay on their grid. */
	s->due_us += s->dev.budget_us;
	if (s->due_us <= now_us) {
		s->due_us = now_us + s->dev.budget_us;
	}
	s->wake_us = fallback_us(s);
	return FW_OK;
}

/* No result although one is due: wait a little, restart once after the timeout, then give up. */
static int32_t sensor_late(struct tof_array *arr, uint32_t index, uint64_t now_us)
{
	struct tof_sensor *s = &arr->sensor[index];

	if (now_us - s->last_result_us < arr->cfg.result_timeout_us) {
		s->wake_us = now_us + TOF_ARRAY_RETRY_US;
		return FW_OK;
	}
	if (s->restarts > 0u) {
		(void)hal_logf(arr->hal, HAL_LOG_ERROR, "vl53l0x[%u]@0x%02x: no result for %u us", index,
			       (uint32_t)s->dev.bus.addr7, (uint32_t)(now_us - s->last_result_us));
		return FW_ERR_TIMEOUT;
	}
	(void)hal_logf(arr->hal, HAL_LOG_WARNING, "vl53l0x[%u]@0x%02x: no result, restarting ranging", index,
		       (uint32_t)s->dev.bus.addr7);
	int32_t rc = vl53l0x_stop(&s->dev);
	if (rc == FW_OK) {
		rc = sensor_start(arr, index, now_us);
	}
	s->restarts = 1u;
	return rc;
}

static int32_t sensor_ranging_run(struct tof_array *arr, uint32_t index, uint64_t now_us)
{
	struct tof_sensor *s = &arr->sensor[index];
	bool ready = false;

	uint32_t fired = s->irq_count; /* one read of the ISR's counter */
	if (fired != s->irq_seen) {
		s->irq_seen = fired;
		return sensor_read(s, now_us); /* the line fired: a result is there */
	}
	if (now_us < s->wake_us) {
		return FW_OK;
	}
	int32_t rc = vl53l0x_result_ready(&s->dev, &ready);
	if (rc != FW_OK) {
		return rc;
	}
	if (!ready) {
		return sensor_late(arr, index, now_us);
	}
	if (s->irq_enabled != 0u && s->irq_missed++ == 0u) {
		(void)hal_logf(arr->hal, HAL_LOG_WARNING, "vl53l0x[%u]@0x%02x: GPIO1 stayed quiet, result polled",
			       index, (uint32_t)s->dev.bus.addr7);
	}
	return sensor_read(s, now_us);
}

/* When a stopping sensor is next looked at without its line: its fallback deadline, not
 * sooner than a retry. */
static uint64_t stop_wake_us(const struct tof_sensor *s, uint64_t now_us)
{
	uint64_t fallback = fallback_us(s);
	return now_us + TOF_ARRAY_RETRY_US > fallback ? now_us + TOF_ARRAY_RETRY_US : fallback;
}

/* The line fired since the last result read (or the stop's check). */
static bool stop_irq_fired(const struct tof_sensor *s)
{
	return s->irq_count != s->irq_seen;
}

static int32_t sensor_stop_begin(struct tof_array *arr, uint32_t index, uint64_t now_us)
{
	struct tof_sensor *s = &arr->sensor[index];
	int32_t rc = FW_OK;

	if (stop_irq_fired(s)) {
		/* A result came just before the stop: read it first. That clears the line, so the
		 * end of the measurement in flight fires it again, and puts the deadline on that one
		 * (the chip's clock and ours drift apart: the grid alone may be one measurement off). */
		s->irq_seen = s->irq_count;
		rc = sensor_read(s, now_us);
	}
	if (rc == FW_OK) {
		rc = vl53l0x_stop(&s->dev);
	}
	if (rc != FW_OK) {
		return rc;
	}
	s->state = TOF_SENSOR_STOPPING;
	s->last_result_us = now_us; /* the stop's start, for its timeout */
	/* the measurement in flight ends when it is due (its GPIO1 edge): no use asking before */
	s->wake_us = stop_wake_us(s, now_us);
	return FW_OK;
}

/* Stopping: the measurement in flight completes; its result is read (and its interrupt so
 * cleared), then the sensor idles. */
static int32_t sensor_stop_run(struct tof_array *arr, uint32_t index, uint64_t now_us)
{
	struct tof_sensor *s = &arr->sensor[index];
	bool done = false;

	bool fired = stop_irq_fired(s);
	if (now_us < s->wake_us && !fired) {
		return FW_OK;
	}
	s->irq_seen = s->irq_count;
	int32_t rc = vl53l0x_stop_poll(&s->dev, &done);
	if (rc != FW_OK) {
		return rc;
	}
	if (!done) {
		if (now_us - s->last_result_us >= arr->cfg.result_timeout_us) {
			(void)hal_logf(arr->hal, HAL_LOG_ERROR, "vl53l0x[%u]@0x%02x: stop not completed in %u us", index,
				       (uint32_t)s->dev.bus.addr7, arr->cfg.result_timeout_us);
			return FW_ERR_TIMEOUT;
		}
		if (fired) {
			/* The line was for a result that completed before the stop: read it (the line
			 * drops) and wait for the edge of the measurement in flight. */
			rc = sensor_read(s, now_us);
			s->wake_us = stop_wake_us(s, now_us);
			return rc;
		}
		s->wake_us = now_us + TOF_ARRAY_RETRY_US;
		return FW_OK;
	}
	bool ready = false;
	rc = vl53l0x_result_ready(&s->dev, &ready);
	if (rc == FW_OK && ready) {
		rc = sensor_read(s, now_us);
	}
	s->irq_seen = s->irq_count;
	s->state = TOF_SENSOR_IDLE;
	s->wake_us = HAL_WAKE_NEVER;
	return rc;
}

/* A step of several transfers is due for the sensor: an initialisation step, a start, a stop
 * or a look whether the stop has completed. Result reads are not. */
static bool heavy_due(const struct tof_array *arr, const struct tof_sensor *s, uint64_t now_us)
{
	switch (s->state) {
	case TOF_SENSOR_INIT:
		return now_us >= s->wake_us;
	case TOF_SENSOR_STOPPING:
		return now_us >= s->wake_us || stop_irq_fired(s);
	case TOF_SENSOR_RANGING:
		return arr->ranging_on == 0u;
	case TOF_SENSOR_IDLE:
		return arr->ranging_on != 0u;
	default:
		return false;
	}
}

/* The one sensor whose heavy step runs in this poll: the next due one, round robin. */
static uint32_t heavy_turn(struct tof_array *arr, uint64_t now_us)
{
	for (uint32_t k = 0; k < TOF_ARRAY_COUNT; k++) {
		uint32_t i = (arr->heavy_next + k) % TOF_ARRAY_COUNT;
		if (heavy_due(arr, &arr->sensor[i], now_us)) {
			arr->heavy_next = (uint8_t)((i + 1u) % TOF_ARRAY_COUNT);
			return i;
		}
	}
	return TOF_ARRAY_COUNT;
}

static int32_t sensor_serve(struct tof_array *arr, uint32_t index, bool turn, uint64_t now_us)
{
	struct tof_sensor *s = &arr->sensor[index];

	if (heavy_due(arr, s, now_us)) {
		if (!turn) {
			return FW_OK; /* a later poll: the caller asks to be called again at once */
		}
		switch (s->state) {
		case TOF_SENSOR_INIT:
			return sensor_init_run(arr, index, now_us);
		case TOF_SENSOR_RANGING:
			return sensor_stop_begin(arr, index, now_us);
		case TOF_SENSOR_STOPPING:
			return sensor_stop_run(arr, index, now_us);
		default:
			return sensor_start(arr, index, now_us);
		}
	}
	return s->state == TOF_SENSOR_RANGING ? sensor_ranging_run(arr, index, now_us) : FW_OK;
}

int32_t tof_array_poll(struct tof_array *arr, uint64_t now_us, uint64_t *next_wake_us)
{
	uint32_t up = 0, initialising = 0;

	if (arr == NULL || next_wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*next_wake_us = HAL_WAKE_NEVER;
	int32_t rc = boot_advance(arr, now_us);
	if (rc != FW_OK) {
		return rc;
	}
	bool booting = arr->state != TOF_ARRAY_STATE_RUNNING;
	if (booting) {
		*next_wake_us = arr->wake_us;
	}
	uint32_t turn = heavy_turn(arr, now_us);
	for (uint32_t i = 0; i < TOF_ARRAY_COUNT; i++) {
		struct tof_sensor *s = &arr->sensor[i];
		rc = sensor_serve(arr, i, i == turn, now_us);
		if (rc != FW_OK) {
			sensor_fault(arr, i, rc);
			continue;
		}
		if (s->state == TOF_SENSOR_OFF || s->state == TOF_SENSOR_FAULT) {
			continue;
		}
		if (s->state == TOF_SENSOR_INIT) {
			initialising++;
		} else {
			up++;
		}
		uint64_t wake = heavy_due(arr, s, now_us) ? now_us : s->wake_us;
		if (s->state == TOF_SENSOR_IDLE && arr->ranging_on != 0u) {
			initialising++; /* up, but not ranging yet */
		}
		if (wake < *next_wake_us) {
			*next_wake_us = wake;
		}
	}
	if (booting || initialising > 0u) {
		return FW_ERR_BUSY;
	}
	return up > 0u ? FW_OK : FW_ERR_DEVICE;
}

int32_t tof_array_reading_get(const struct tof_array *arr, uint8_t index, uint64_t now_us,
			      struct tof_reading *out)
{
	if (arr == NULL || out == NULL || index >= TOF_ARRAY_COUNT) {
		return FW_ERR_INVALID_ARG;
	}
	const struct tof_sensor *s = &arr->sensor[index];
	*out = s->reading;
	out->fault = s->fault;
	if (out->valid != 0u && now_us - out->time_us > arr->cfg.stale_after_us) {
		out->valid = 0u;
	}
	return FW_OK;
}
