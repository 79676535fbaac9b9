/*
 * MPU6050 driver: boot, configuration, FIFO records of the acceleration normal to the plate.
 *
 * References: [RM] MPU-6000/MPU-6050 Register Map and Descriptions rev 4.2, [PS] Product
 * Specification rev 3.4.
 *
 * The driver never waits. It is a small state machine driven by two calls that say when they
 * want to run next:
 *
 *   mpu6050_init()          validates the configuration; no bus traffic.
 *   mpu6050_poll()          boots the chip: WHO_AM_I check (before anything is written),
 *                           DEVICE_RESET, the 100 ms reset wait [RM 4.28] (returned to the
 *                           caller as a wake-up time; a chip that still NACKs then is
 *                           given MPU6050_RESET_GRACE_US more), the chip must then read back asleep
 *                           (PWR_MGMT_1 = 0x40), wake-up with the PLL clock, configuration,
 *                           read-back check. FW_ERR_BUSY until ready, then FW_OK.
 *   mpu6050_record_start()  resets and enables the FIFO (accelerometer X, Y, Z: 6 bytes per
 *                           sample) for a record of n samples of the configured normal axis.
 *   mpu6050_record_poll()   drains the FIFO into the record. FW_ERR_BUSY until the record is
 *                           full, then FW_OK (FIFO off again, state READY).
 *   mpu6050_irq()           the INT pin rose (at the time the caller's ISR took): recorded for
 *                           the next record_poll(), which uses it to timestamp sample 0.
 *
 * When sample 0 was taken. The record's samples are taken on the chip's sample clock, which
 * runs from its wake-up, not from the FIFO start: sample 0 falls anywhere in the period after
 * mpu6050_record_start(). To know where, the driver enables DATA_RDY_EN [RM 4.15] with the
 * FIFO; the chip raises DATA_RDY_INT "each time a write operation to all of the sensor
 * registers has been completed" [RM 4.14, 4.16], i.e. at each sample, and with LATCH_INT_EN
 * the INT pin stays high until INT_STATUS is read, so the first edge after the record starts
 * is a sample's own instant. The caller timestamps it in its ISR and hands it over with
 * mpu6050_irq(); the next record_poll() disables DATA_RDY_EN again (one interrupt per record,
 * not one per sample) and works out which sample the edge was: the FIFO count it reads
 * (all samples since the FIFO start) and the number of sample instants between the edge and
 * the read give it exactly (mpu6050_first_sample_resolve()), so an edge that raced the FIFO
 * start (a sample between the INT_STATUS clear and the FIFO enable, or between the FIFO
 * enable and the interrupt enable) is still placed right. rec.first_sample_us is then the
 * edge's time plus or minus whole periods, on the caller's clock (rec.stamp EXACT). Without
 * an interrupt line, if no edge was handed over before the record is full, or if the count
 * reads cannot place the edge (MPU6050_STAMP_BUSY_MAX), it is start_us + period / 2, within
 * half a period (rec.stamp ESTIMATED). An overflow restart
 * arms DATA_RDY again for the restarted record.
 *
 * Sample rate. [RM 4.2]: Sample Rate = Gyroscope Output Rate / (1 + SMPLRT_DIV), with the gyro
 * output rate 8 kHz when the DLPF is off (DLPF_CFG 0 or 7) and 1 kHz when it is on; the
 * accelerometer itself outputs at 1 kHz, so above 1 kHz samples repeat. With the DLPF on, 400 Hz
 * is not reachable: 1000 / 3 = 333.3 Hz is the nearest rate (error 66.7 Hz against 100 Hz for
 * 500 Hz). With the DLPF off 400 Hz is exact (SMPLRT_DIV 19), but each sample then carries the
 * latest 1 kHz accelerometer output: samples are evenly spaced in time, their data are not
 * (they are 2 or 3 ms apart). mpu6050_rate_compute() gives the rate the chip really runs at.
 *
 * FIFO overflow. The FIFO holds 1024 bytes [PS 7.17]; when full, the oldest bytes are lost and
 * FIFO_OFLOW_INT is set [RM 4.31]. The driver enables FIFO_OFLOW on the INT pin (latched, active
 * high) and the pin's HAL interrupt line, so an overflow wakes the caller at once: the caller
 * then calls mpu6050_record_poll(), which sees it. As 1024 is not a multiple of the 6-byte frame, what remains
 * is misaligned: the driver never computes on it. On FIFO_OFLOW_INT (or a byte count that is
 * not a whole number of frames) it resets the FIFO, restarts the record from sample 0 and
 * counts the restart; after more than `max_overflow_restarts` restarts of one record it enters its
 * fault state with FW_ERR_OVERFLOW. record_poll's next wake-up keeps the FIFO at most half full
 * (85 samples) when the caller honours it.
 *
 * A record that does not fill. A chip that browns out and comes back with its reset values
 * [RM 3] is asleep with its FIFO off: FIFO_COUNT reads 0 for ever, without an overflow. So a
 * count of 0 read two periods or more after the FIFO (re)started or was last counted makes
 * the driver read PWR_MGMT_1: SLEEP set means the chip reset, FW_ERR_DEVICE (logged). Whatever
 * else stops the samples, a record not full by start_us + n_samples * period * 5/4 +
 * cfg.record_margin_ms (from its last restart) ends in FW_ERR_TIMEOUT, logged with the samples
 * it holds; record_poll's wake-up is never later than that deadline.
 *
 * Errors and retries. Every transfer is checked, logged in one line naming the instance
 * ("mpu6050[0]@0x68: read FIFO_COUNT failed (-4)") and returned. The datasheets prescribe no
 * retry; an I2C NACK means the slave could not take the byte now (I2C specification UM10204
 * 3.1.6), so a NACKed transfer is repeated at once, MPU6050_I2C_ATTEMPTS times in all. A NACKed
 * address does not change the chip's state, so the repeat is safe (a FIFO burst read that is
 * refused has popped nothing). A timeout (a chip holding the bus) is not retried. Any failure
 * after the retries puts the device in MPU6050_STATE_FAULT with the code in `fault`; every later
 * call returns that code until mpu6050_init() is called again. Data faults: WHO_AM_I other than
 * 0x68 -> FW_ERR_DEVICE_ID (nothing is written to the chip); not asleep after reset, or a
 * configuration register that does not read back -> FW_ERR_DEVICE; `stuck_run_samples`
 * identical samples in a row (impossible with the sensor's noise: a frozen output) ->
 * FW_ERR_DEVICE.
 */
#ifndef SWARMFW_MPU6050_H
#define SWARMFW_MPU6050_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/hal.h"
#include "swarmfw/i2c_regs.h"

#define MPU6050_ADDR_AD0_LOW 0x68
#define MPU6050_ADDR_AD0_HIGH 0x69
#define MPU6050_WHO_AM_I_VALUE 0x68 /* [RM 4.32]: bits 6:1, AD0 not reflected */
#define MPU6050_RESET_WAIT_US 100000 /* [RM 4.28]: wait 100 ms after DEVICE_RESET */
/* The wait is measured on the robot's clock, which may run fast of the chip's: a chip that
 * still NACKs at its end is asked again every MPU6050_RESET_RETRY_US for this long (5 %,
 * more than an uncalibrated oscillator's error) before the NACK counts as a fault. */
#define MPU6050_RESET_GRACE_US 5000
#define MPU6050_RESET_RETRY_US 1000
#define MPU6050_FIFO_BYTES 1024
#define MPU6050_FRAME_BYTES 6 /* one FIFO sample: ACCEL_X, Y, Z, big-endian */
/* Frames per FIFO burst read, and per record poll: 72 bytes are 679 I2C bits at 400 kHz,
 * 1.70 ms of the polled bus, so a poll stays within the 2 ms a step may take. */
#define MPU6050_FIFO_CHUNK_FRAMES 12
#define MPU6050_I2C_ATTEMPTS 3
#define MPU6050_DLPF_CFG_MAX 7
#define MPU6050_SMPLRT_DIV_MAX 255
/* Timestamping sample 0 (see above): a FIFO count read is taken to lie within this many µs
 * (ISR latency, clock quantisation) plus 1/64 of the time since the edge (1.6 %: the MEMS
 * oscillators the chip may clock from vary by 1 % over temperature [PS 7.15]) of its clock
 * bracket; a read that may have straddled a sample is not used, the driver asks to be
 * polled again half a period later. */
/* A record's slack beyond a quarter more than its nominal length (cfg.record_margin_ms). */
#define MPU6050_RECORD_MARGIN_MS 100
#define MPU6050_STAMP_GUARD_US 4
#define MPU6050_STAMP_GUARD_SHIFT 6
/* A count read that straddled a sample is tried again half a period later, at most this many
 * times; and not at all once the guard is half a period or more (a first read that came late:
 * the bracket then always holds a sample instant). Sample 0 is then estimated (logged). */
#define MPU6050_STAMP_BUSY_MAX 4

/* ACCEL_CONFIG AFS_SEL: full scale and sensitivity [PS 6.2]. */
enum mpu6050_accel_range {
	MPU6050_ACCEL_2G = 0,  /* 16384 LSB/g */
	MPU6050_ACCEL_4G = 1,  /*  8192 LSB/g */
	MPU6050_ACCEL_8G = 2,  /*  4096 LSB/g */
	MPU6050_ACCEL_16G = 3, /*  2048 LSB/g */
};

/* GYRO_CONFIG FS_SEL: full scale and sensitivity [PS 6.1]. */
enum mpu6050_gyro_range {
	MPU6050_GYRO_250DPS = 0,  /* 131 LSB/(deg/s) */
	MPU6050_GYRO_500DPS = 1,  /* 65.5 */
	MPU6050_GYRO_1000DPS = 2, /* 32.8 */
	MPU6050_GYRO_2000DPS = 3, /* 16.4 */
};

enum mpu6050_axis {
	MPU6050_AXIS_X = 0,
	MPU6050_AXIS_Y = 1,
	MPU6050_AXIS_Z = 2, /* normal to the plate when the robot stands on it */
};

enum mpu6050_state {
	MPU6050_STATE_OFF = 0,       /* initialised, no bus traffic yet */
	MPU6050_STATE_RESETTING = 1, /* DEVICE_RESET issued; waiting for `wake_us` */
	MPU6050_STATE_READY = 2,     /* configured, FIFO off */
	MPU6050_STATE_RECORDING = 3, /* a record is being filled */
	MPU6050_STATE_FAULT = 4,     /* stopped; `fault` says why */
	MPU6050_STATE_STREAMING = 5, /* the gyro stream runs (the robot moves) */
};

/* How rec.first_sample_us was obtained. */
enum mpu6050_stamp {
	MPU6050_STAMP_NONE = 0,      /* no record started */
	MPU6050_STAMP_WAITING = 1,   /* DATA_RDY armed; the first sample's edge has not come */
	MPU6050_STAMP_EDGE = 2,      /* mpu6050_irq() recorded the edge (rec.irq_us) */
	MPU6050_STAMP_RESOLVING = 3, /* DATA_RDY disarmed; the count read straddled a sample */
	MPU6050_STAMP_EXACT = 4,     /* first_sample_us: sample 0's DATA_RDY instant */
	MPU6050_STAMP_ESTIMATED = 5, /* first_sample_us = start_us + period / 2 (no edge) */
};

struct mpu6050_config {
	uint8_t addr7;            /* MPU6050_ADDR_AD0_LOW or _HIGH */
	uint8_t instance;         /* number in log lines */
	uint8_t dlpf_cfg;         /* CONFIG DLPF_CFG, 0..6 (7 is reserved) */
	uint8_t accel_range;      /* enum mpu6050_accel_range */
	uint8_t gyro_range;       /* enum mpu6050_gyro_range */
	uint8_t normal_axis;      /* enum mpu6050_axis recorded by the record API */
	uint8_t max_overflow_restarts; /* restarts of one record allowed before FW_ERR_OVERFLOW, 1..255 */
	uint8_t irq_line;         /* enum hal_irq_line of the INT pin (HAL_IRQ_IMU) */
	uint16_t stuck_run_samples; /* identical samples in a row that mean "stuck"; 0: no check */
	uint16_t record_margin_ms; /* a record not full by start + n_samples * period * 5/4 + this
				    * ends in FW_ERR_TIMEOUT, 1..60000 (MPU6050_RECORD_MARGIN_MS) */
	uint32_t sample_rate_hz;  /* requested; the nearest achievable rate is used */
};

/* The sample rate the chip really runs at for one (requested rate, DLPF_CFG). */
struct mpu6050_rate {
	uint32_t gyro_output_hz; /* 8000 (DLPF_CFG 0 or 7) or 1000 */
	uint32_t smplrt_div;     /* SMPLRT_DIV, 0..255 */
	uint32_t period_us;      /* exact sample period: (1 + div) * 125 or * 1000 us */
	uint32_t rate_mhz;       /* sample rate in millihertz, rounded to nearest */
	bool exact;              /* the requested rate is met exactly */
};

/* One sample of the sensor registers, raw two's complement [RM 4.17-4.19]. */
struct mpu6050_sample {
	int16_t accel[3];
	int16_t temp;
	int16_t gyro[3];
};

struct mpu6050_record {
	int16_t *buf;        /* caller's buffer of n_samples */
	uint32_t n_samples;
	uint32_t filled;     /* samples stored so far */
	uint32_t restarts;   /* overflow restarts during this record */
	uint32_t overflows;  /* overflows seen during this record */
	uint64_t start_us;   /* when the FIFO was (re)started; sample 0 follows within a period */
	uint64_t first_sample_us; /* when sample 0 was taken, caller's clock (see `stamp`) */
	uint64_t irq_us;     /* the INT edge handed over by mpu6050_irq() */
	uint64_t count_us;   /* when FIFO_COUNT was last read */
	uint32_t backlog;    /* frames that FIFO_COUNT showed and are not read yet */
	uint32_t stamp;      /* enum mpu6050_stamp */
	int16_t last;        /* last stored sample (stuck check) */
	uint16_t run;        /* identical samples in a row (stuck check) */
	uint8_t stamp_busy;  /* count reads that straddled a sample (MPU6050_STAMP_BUSY_MAX) */
};

struct mpu6050_dev {
	const struct hal *hal;
	struct i2c_regs_target bus; /* the chip on its bus, built once by mpu6050_init() */
	struct mpu6050_config cfg;
	struct mpu6050_rate rate;  /* what the chip runs at once configured */
	uint32_t state;            /* enum mpu6050_state */
	int32_t fault;             /* enum fw_status that stopped it, else FW_OK */
	uint64_t wake_us;          /* when the reset wait ends */
	bool irq_line_ok;          /* the INT pin reaches an interrupt line (DATA_RDY is usable) */
	struct mpu6050_record rec;
	uint8_t scratch[MPU6050_FIFO_CHUNK_FRAMES * MPU6050_FRAME_BYTES];
};

/* Defaults: 0x68, DLPF_CFG 1 (184 Hz), +-2 g, +-250 deg/s, z normal, 400 Hz requested,
 * stuck check 64 samples, 3 overflow restarts, INT on HAL_IRQ_IMU. */
void mpu6050_config_default(struct mpu6050_config *cfg);

/*
 * Pure: the divider and the real rate for `requested_hz` with `dlpf_cfg`. The nearest
 * achievable rate wins (compared exactly in integers); a tie takes the higher rate. Requests
 * above the gyro output rate give divider 0, below it / 256 divider 255.
 * Returns FW_ERR_INVALID_ARG for requested_hz 0, dlpf_cfg > 7 or a NULL `out`.
 */
int32_t mpu6050_rate_compute(uint32_t requested_hz, uint8_t dlpf_cfg, struct mpu6050_rate *out);

/*
 * Validates `cfg` and prepares `dev` (state OFF). No bus traffic. Returns FW_ERR_INVALID_ARG
 * for NULL pointers, FW_ERR_CONFIG for a field out of range.
 */
int32_t mpu6050_init(struct mpu6050_dev *dev, const struct hal *hal, const struct mpu6050_config *cfg);

/*
 * Runs the boot state machine. Returns FW_ERR_BUSY while booting (*next_wake_us says when to
 * call again), FW_OK once READY or RECORDING (*next_wake_us = FW_WAKE_NEVER), or the fault
 * code.
 */
int32_t mpu6050_poll(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us);

/*
 * Starts a record of `n_samples` int16 samples of the normal axis into `buf` (raw, scale of
 * the configured range; see mpu6050_accel_raw_to_ug). Returns FW_ERR_STATE unless READY
 * (FW_ERR_BUSY while booting), FW_ERR_INVALID_ARG for a NULL buffer or 0 samples, a bus error.
 */
int32_t mpu6050_record_start(struct mpu6050_dev *dev, int16_t *buf, uint32_t n_samples, uint64_t now_us);

/*
 * Moves what the FIFO holds into the record. FW_ERR_BUSY: not full yet, call again at
 * *next_wake_us. FW_OK: full (the FIFO is disabled, state READY). Otherwise the fault code
 * (FW_ERR_OVERFLOW after too many restarts, FW_ERR_DEVICE for a stuck output, a bus error).
 * FW_ERR_STATE when no record runs.
 */
int32_t mpu6050_record_poll(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us);

/*
 * The INT pin rose at `irq_us` (the caller's clock, taken in its ISR). No bus traffic: only
 * recorded, when a record waits for its first sample's edge and `irq_us` is not older than
 * the record's start; the next mpu6050_record_poll() uses it. Call it from the main loop
 * before that poll (or from the ISR, if the poll cannot run at the same time). Returns
 * FW_ERR_INVALID_ARG for a NULL `dev`, else FW_OK (whether the edge was used or not).
 */
int32_t mpu6050_irq(struct mpu6050_dev *dev, uint64_t irq_us);

/* Pure: how far (us) a FIFO count read may lie outside its clock bracket, `elapsed_us`
 * after the edge: MPU6050_STAMP_GUARD_US + elapsed_us / 2^MPU6050_STAMP_GUARD_SHIFT. */
uint64_t mpu6050_stamp_guard_us(uint64_t elapsed_us);

/*
 * Pure: sample 0's time from a DATA_RDY edge. The edge at `irq_us` is a sample instant; the
 * samples since are irq_us + j * period_us. A FIFO count read taken between `before_us` and
 * `after_us` (irq_us <= before_us <= after_us, one clock) found `total` samples since the
 * FIFO start. If m sample instants from irq_us on lie at or before the read wherever in the
 * bracket it happened (widened by MPU6050_STAMP_GUARD_US + elapsed / 2^GUARD_SHIFT), the
 * last sample counted is irq_us + (m - 1) P, so sample 0 is irq_us + (m - total) P.
 * Returns FW_OK with *first_us; FW_ERR_BUSY when the read may have straddled a sample
 * instant (read again off the grid); FW_ERR_DEVICE when the count cannot go with the edge
 * (|m - total| > 1: the edge was not one of the record's first samples);
 * FW_ERR_INVALID_ARG for a NULL out, period 0 or times out of order.
 */
int32_t mpu6050_first_sample_resolve(uint64_t irq_us, uint64_t before_us, uint64_t after_us,
				     uint32_t total, uint32_t period_us, uint64_t *first_us);

/*
 * The gyro stream, for the heading while the robot moves: the FIFO holds GYRO_ZOUT only, one
 * 2-byte sample per sample period (1024 bytes: 512 samples, 1.5 s at 333.3 Hz, between two
 * reads). mpu6050_gyro_stream_start() needs READY (FW_ERR_BUSY while booting, FW_ERR_STATE
 * while a record runs). mpu6050_gyro_stream_read() drains the FIFO: *sum_raw is the sum of
 * the raw z rates of its *count samples (rate in LSB: 131 per deg/s at +-250 deg/s [PS 6.1]),
 * so the heading change since the last read is sum * period / sensitivity. After a FIFO
 * overflow it restarts the stream and returns FW_ERR_OVERFLOW (those samples are lost).
 * Stop it with mpu6050_record_stop().
 */
int32_t mpu6050_gyro_stream_start(struct mpu6050_dev *dev);
int32_t mpu6050_gyro_stream_read(struct mpu6050_dev *dev, int32_t *sum_raw, uint32_t *count);

/* Abandons the record or the gyro stream (FIFO off), state READY. FW_ERR_STATE when neither
 * runs. */
int32_t mpu6050_record_stop(struct mpu6050_dev *dev);

/* Burst-reads the 14 sensor registers (one sampling instant [RM 4.17]). Needs READY or
 * RECORDING. */
int32_t mpu6050_sample_read(struct mpu6050_dev *dev, struct mpu6050_sample *out);

/* Pure conversions (the range argument is masked to 0..3).
 * Acceleration in micro-g: raw * 10^6 / (16384 >> range) = raw * 15625 / (256 >> range),
 * rounded half away from zero; |result| <= 16 g fits int32. */
int32_t mpu6050_accel_raw_to_ug(int16_t raw, uint8_t accel_range);
/* Angular rate in milli-degrees per second: raw * 1000 / sensitivity, sensitivity 131, 65.5,
 * 32.8, 16.4 LSB per deg/s held as exact fractions (131/1, 131/2, 164/5, 82/5). */
int32_t mpu6050_gyro_raw_to_mdps(int16_t raw, uint8_t gyro_range);
/* Temperature in milli-degrees Celsius: raw / 340 + 36.53 degC [RM 4.18], i.e.
 * raw * 50 / 17 + 36530, rounded. */
int32_t mpu6050_temp_raw_to_mdegc(int16_t raw);

#endif /* SWARMFW_MPU6050_H */
