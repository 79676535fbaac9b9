/*
 * The three VL53L0X of the front PCB: boot with XSHUT, one address each, ST's initialisation,
 * ranging served by the GPIO1 interrupts, ranging switched on and off.
 *
 * Boot. All three answer at 0x29 after power-up, so they cannot be told apart on the bus:
 * every XSHUT is driven low (all in reset) for `reset_hold_us`; then, one sensor at a time,
 * its XSHUT goes high, the array waits VL53L0X_BOOT_US (1.2 ms, the datasheet's boot time),
 * checks the model ID at 0x29 and moves the sensor to its own address (`addr7[i]`), and
 * releases the next. A sensor at its address runs ST's initialisation (vl53l0x_init_step, with
 * the profile's parameters) alongside the others; then its GPIO1 line
 * (HAL_IRQ_TOF0 + i) is enabled and, if ranging is on, back-to-back ranging starts. A sensor
 * that fails any step is put back in reset (its XSHUT low, its line disabled) and marked
 * faulty; the others go on.
 *
 * Interrupts. tof_array_irq() only records that sensor i's line fired (a counter the ISR alone
 * writes; no bus traffic): call it from the ISR, or from fw_irq on the host. The next
 * tof_array_poll() reads the result of each sensor whose line fired (12 bytes, then the clear
 * that drops the line). A line that never fires is served by polling: TOF_ARRAY_IRQ_GRACE_US
 * after a measurement was due, poll reads RESULT_INTERRUPT_STATUS and, if ready, the result
 * (counted in `irq_missed`); if not, it waits in steps of TOF_ARRAY_RETRY_US, restarts a sensor
 * that gives no result for `result_timeout_us` once (stop, start), and faults it with
 * FW_ERR_TIMEOUT if it still gives none. Bus errors after the driver's retries make that sensor
 * faulty with the bus code; a wrong model ID with FW_ERR_DEVICE_ID. When no sensor is left,
 * poll returns FW_ERR_DEVICE.
 *
 * Ranging on and off. tof_array_ranging_set(arr, false) makes the next polls stop each ranging
 * sensor with ST's stop sequence and wait until the measurement in flight has completed (page
 * 1 0x04, ST's VL53L0X_GetStopCompletedStatus, read when its GPIO1 line fires, or from
 * TOF_ARRAY_IRQ_GRACE_US after it is due in steps of TOF_ARRAY_RETRY_US; `result_timeout_us`
 * at most, else FW_ERR_TIMEOUT); tof_array_ranging_set(arr, true) starts back-to-back ranging again (ST's
 * start sequence). Ranging is on after tof_array_init; a call during boot decides whether the
 * sensors start when their initialisation ends.
 *
 * Poll never waits: FW_ERR_BUSY while booting, initialising or starting (*next_wake_us: when
 * to call again; now_us means at once), then FW_OK with *next_wake_us the earliest of the
 * fallback deadlines and the pending steps (an interrupt may come sooner). A poll runs at most
 * one step of several transfers for one sensor, round robin (an initialisation step: at most 9
 * transfers; a start: 8; a stop: 6; a stop check: 3, or 13 when it finds the stop done and reads
 * the last result), besides a boot's ID check and address change (3) and the result reads (2
 * per sensor whose line fired): about 2 ms of bus time at 400 kHz at worst.
 *
 * Readings: the latest measurement of each sensor: range in mm, ST's range status (valid,
 * sigma, signal, min range, phase, hardware fail) and the sigma estimate; `valid` only for a
 * valid range not older than `stale_after_us`; `status` says valid, out of range (signal or
 * phase fail: nothing usable within range, range 8190), too near (min range fail), invalid (the
 * others), faulty, none.
 */
#ifndef SWARMFW_TOF_ARRAY_H
#define SWARMFW_TOF_ARRAY_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/hal.h"
#include "swarmfw/vl53l0x.h"

#define TOF_ARRAY_COUNT 3
#define TOF_ARRAY_RETRY_US 1000     /* poll again this soon when a result is not ready yet */
#define TOF_ARRAY_IRQ_GRACE_US 2000 /* a measurement due this long ago without interrupt: poll */

enum tof_array_state {
	TOF_ARRAY_STATE_OFF = 0,     /* initialised, nothing driven yet */
	TOF_ARRAY_STATE_RESET = 1,   /* all XSHUT low, waiting reset_hold_us */
	TOF_ARRAY_STATE_BOOTING = 2, /* sensor boot_index released, waiting its boot */
	TOF_ARRAY_STATE_RUNNING = 3, /* every sensor addressed (some may still initialise) */
};

enum tof_sensor_state {
	TOF_SENSOR_OFF = 0,      /* not booted yet */
	TOF_SENSOR_RANGING = 1,
	TOF_SENSOR_FAULT = 2,    /* held in reset; `fault` says why */
	TOF_SENSOR_INIT = 3,     /* at its address, ST's initialisation running */
	TOF_SENSOR_STOPPING = 4, /* stop sequence sent, the last measurement completing */
	TOF_SENSOR_IDLE = 5,     /* initialised, not ranging */
};

enum tof_reading_status {
	TOF_READING_NONE = 0,         /* no measurement yet */
	TOF_READING_VALID = 1,        /* a target at range_mm */
	TOF_READING_OUT_OF_RANGE = 2, /* nothing usable within range (signal or phase fail) */
	TOF_READING_INVALID = 3,      /* sigma or hardware fail, or no update */
	TOF_READING_FAULT = 4,        /* the sensor is faulty */
	TOF_READING_TOO_NEAR = 5,     /* min range fail: something nearer than the sensor ranges */
};

struct tof_array_config {
	uint8_t addr7[TOF_ARRAY_COUNT]; /* addresses given at boot, distinct, not 0x29 */
	uint8_t profile;            /* enum vl53l0x_profile */
	uint32_t timing_budget_us;  /* 0: the profile's; else >= 20000 */
	uint32_t reset_hold_us;     /* XSHUT low time before the first release, >= 1 */
	uint32_t result_timeout_us; /* no result this long: restart, then fault (> budget) */
	uint32_t stale_after_us;    /* a reading older than this is not valid (> budget) */
};

struct tof_reading {
	uint16_t range_mm;
	uint8_t valid;         /* 1: range_mm is a fresh, valid distance */
	uint8_t status;        /* enum tof_reading_status */
	uint8_t device_status; /* raw device range status of the last measurement */
	uint8_t range_status;  /* enum vl53l0x_range_status of the last measurement */
	uint16_t sigma_mm_q8;  /* ST's sigma estimate of the last measurement, mm 8.8 */
	int32_t fault;         /* the sensor's fault code, FW_OK if none */
	uint32_t count;        /* measurements read so far */
	uint64_t time_us;      /* when the last measurement was read */
};

struct tof_sensor {
	struct vl53l0x_dev dev;
	struct tof_reading reading;
	uint32_t state;          /* enum tof_sensor_state */
	int32_t fault;
	uint64_t due_us;         /* when the next measurement should be complete */
	uint64_t last_result_us; /* last result (or start) */
	uint64_t wake_us;        /* the next init or stop step */
	uint32_t restarts;       /* restarts since the last result */
	uint32_t irq_seen;       /* irq_count as of the last time poll served the line */
	volatile uint32_t irq_count; /* written only by tof_array_irq (the ISR) */
	uint32_t irq_time_us;    /* low 32 bits of now_us at the last tof_array_irq */
	uint32_t irq_missed;     /* results that came by polling, the line having stayed quiet */
	uint8_t irq_enabled;     /* the line is enabled at the HAL */
	uint8_t reserved[3];
};

struct tof_array {
	const struct hal *hal;
	struct tof_array_config cfg;
	struct vl53l0x_profile_params profile; /* the profile's parameters, budget as configured */
	struct tof_sensor sensor[TOF_ARRAY_COUNT];
	uint32_t state;      /* enum tof_array_state */
	uint32_t boot_index; /* sensor being booted */
	uint64_t wake_us;
	uint8_t ranging_on;  /* as last set by tof_array_ranging_set (1 after init) */
	uint8_t heavy_next;  /* the sensor whose multi-transfer step comes next (round robin) */
	uint8_t reserved[6];
};

/* Addresses 0x2A, 0x2B, 0x2C; default profile (33 ms); 1 ms reset hold; 100 ms timeout;
 * 100 ms stale. */
void tof_array_config_default(struct tof_array_config *cfg);

/* Validates `cfg` (FW_ERR_CONFIG) and prepares `arr`. No hardware access. */
int32_t tof_array_init(struct tof_array *arr, const struct hal *hal, const struct tof_array_config *cfg);

/* Boots, initialises, then serves the sensors. FW_ERR_BUSY while booting or initialising,
 * FW_OK while at least one sensor is up (ranging or not), FW_ERR_DEVICE when none is left, a
 * HAL error if an XSHUT pin cannot be driven. FW_ERR_INVALID_ARG for NULL pointers. */
int32_t tof_array_poll(struct tof_array *arr, uint64_t now_us, uint64_t *next_wake_us);

/* Records that sensor `index`'s GPIO1 line fired (ISR-safe: no bus traffic, one counter
 * written). FW_ERR_INVALID_ARG for a bad index or NULL. */
int32_t tof_array_irq(struct tof_array *arr, uint8_t index, uint64_t now_us);

/* Ranging on (back-to-back) or off (ST's stop sequence); takes effect at the next polls. */
int32_t tof_array_ranging_set(struct tof_array *arr, bool on);

/* The latest reading of sensor `index` as of `now_us` (validity includes freshness).
 * FW_ERR_INVALID_ARG for a bad index or NULL pointer. */
int32_t tof_array_reading_get(const struct tof_array *arr, uint8_t index, uint64_t now_us,
			      struct tof_reading *out);

#endif /* SWARMFW_TOF_ARRAY_H */
