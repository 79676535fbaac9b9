/*
 * MPU6050 driver: bus access with retries, the boot state machine and FIFO records.
 * The pure conversions are in mpu6050_convert.c. See swarmfw/mpu6050.h for the contract.
 */
#include "swarmfw/mpu6050.h"
#include "swarmfw/i2c_regs.h"

#include <stddef.h>

#include "swarmfw/status.h"

/* Registers [RM 3]. */
#define REG_SMPLRT_DIV 0x19u
#define REG_CONFIG 0x1Au
#define REG_GYRO_CONFIG 0x1Bu
#define REG_ACCEL_CONFIG 0x1Cu
#define REG_FIFO_EN 0x23u
#define REG_INT_PIN_CFG 0x37u
#define REG_INT_ENABLE 0x38u
#define REG_INT_STATUS 0x3Au
#define REG_ACCEL_XOUT_H 0x3Bu
#define REG_USER_CTRL 0x6Au
#define REG_PWR_MGMT_1 0x6Bu
#define REG_FIFO_COUNTH 0x72u
#define REG_FIFO_R_W 0x74u
#define REG_WHO_AM_I 0x75u

#define PWR1_DEVICE_RESET 0x80u
#define PWR1_RESET_VALUE 0x40u  /* [RM 3]: register 107 resets to 0x40: SLEEP */
#define PWR1_SLEEP 0x40u        /* [RM 4.28]: SLEEP; set by a power-on reset */
#define PWR1_CLKSEL_PLL_XGYRO 0x01u /* [RM 4.28]: a gyro reference is recommended */
#define USER_CTRL_FIFO_EN 0x40u
#define USER_CTRL_FIFO_RESET 0x04u
#define FIFO_EN_ACCEL 0x08u
#define FIFO_EN_ZG 0x10u
#define GYRO_FRAME_BYTES 2u /* one FIFO sample of the gyro stream: GYRO_ZOUT, big-endian */
#define INT_PIN_CFG_LATCH 0x20u /* INT active high, push-pull, held until INT_STATUS is read */
#define INT_FIFO_OFLOW 0x10u
#define INT_DATA_RDY 0x01u /* [RM 4.15, 4.16]: set at every sample (all sensor registers written) */
#define FS_SEL_SHIFT 3u

#define FIFO_MAX_FRAMES (MPU6050_FIFO_BYTES / MPU6050_FRAME_BYTES) /* 170 */
#define STUCK_RUN_DEFAULT 64u

void mpu6050_config_default(struct mpu6050_config *cfg)
{
	if (cfg == NULL) {
		return;
	}
	*cfg = (struct mpu6050_config){
		.addr7 = MPU6050_ADDR_AD0_LOW,
		.instance = 0,
		.dlpf_cfg = 1,
		.accel_range = MPU6050_ACCEL_2G,
		.gyro_range = MPU6050_GYRO_250DPS,
		.normal_axis = MPU6050_AXIS_Z,
		.max_overflow_restarts = 3,
		.irq_line = HAL_IRQ_IMU,
		.stuck_run_samples = STUCK_RUN_DEFAULT,
		.record_margin_ms = MPU6050_RECORD_MARGIN_MS,
		.sample_rate_hz = 400,
	};
}

/* ---- rate ---------------------------------------------------------------------------------- */

static uint32_t gyro_output_hz(uint8_t dlpf_cfg)
{
	/* [RM 4.2]: 8 kHz when the DLPF is disabled (DLPF_CFG = 0 or 7), 1 kHz when enabled. */
	return (dlpf_cfg == 0u || dlpf_cfg == 7u) ? 8000u : 1000u;
}

static uint32_t clamp_divisor(uint32_t q)
{
	if (q < 1u) {
		return 1u;
	}
	return q > MPU6050_SMPLRT_DIV_MAX + 1u ? MPU6050_SMPLRT_DIV_MAX + 1u : q;
}

/* |R - f q|: the rate error of divisor q times q (the error itself is |R/q - f|). */
static uint64_t scaled_error(uint32_t r_hz, uint32_t f_hz, uint32_t q)
{
	uint64_t fq = (uint64_t)f_hz * q;
	return fq > r_hz ? fq - r_hz : (uint64_t)r_hz - fq;
}

int32_t mpu6050_rate_compute(uint32_t requested_hz, uint8_t dlpf_cfg, struct mpu6050_rate *out)
{
	if (out == NULL || requested_hz == 0u || dlpf_cfg > MPU6050_DLPF_CFG_MAX) {
		return FW_ERR_INVALID_ARG;
	}
	uint32_t r = gyro_output_hz(dlpf_cfg);
	uint32_t q_lo = clamp_divisor(r / requested_hz);
	uint32_t q_hi = clamp_divisor(r / requested_hz + 1u);
	/* err(q) = |R - f q| / q; compare err(q_lo) <= err(q_hi) without dividing. A tie keeps
	 * q_lo, the higher rate. */
	uint64_t lhs = scaled_error(r, requested_hz, q_lo) * q_hi;
	uint64_t rhs = scaled_error(r, requested_hz, q_hi) * q_lo;
	uint32_t q = lhs <= rhs ? q_lo : q_hi;

	*out = (struct mpu6050_rate){
		.gyro_output_hz = r,
		.smplrt_div = q - 1u,
		.period_us = q * (1000000u / r),
		.rate_mhz = (uint32_t)(((uint64_t)r * 1000u + q / 2u) / q),
		.exact = (r % q == 0u) && (r / q == requested_hz),
	};
	return FW_OK;
}

/* ---- bus access ------------------------------------------------------------------------------ */

static int32_t reg_read(struct mpu6050_dev *dev, uint8_t reg, uint8_t *buf, uint16_t len, const char *what)
{
	return i2c_regs_read(&dev->bus, reg, buf, len, what);
}

/* Writes `len` bytes to consecutive registers from `reg` (auto-increment [PS 9.3]). */
static int32_t regs_write(struct mpu6050_dev *dev, uint8_t reg, const uint8_t *values, uint8_t len,
			  const char *what)
{
	return i2c_regs_write(&dev->bus, reg, values, len, what);
}

static int32_t reg_write(struct mpu6050_dev *dev, uint8_t reg, uint8_t value, const char *what)
{
	return regs_write(dev, reg, &value, 1u, what);
}

static int32_t fault_enter(struct mpu6050_dev *dev, int32_t rc)
{
	dev->state = MPU6050_STATE_FAULT;
	dev->fault = rc;
	(void)hal_logf(dev->hal, HAL_LOG_ERROR, "mpu6050[%u]@0x%02x: fault (%d)", (uint32_t)dev->cfg.instance,
		       (uint32_t)dev->cfg.addr7, rc);
	return rc;
}

/* ---- init and boot ----------------------------------------------------------------------------- */

static int32_t config_check(const struct mpu6050_config *cfg)
{
	bool ok = (cfg->addr7 == MPU6050_ADDR_AD0_LOW || cfg->addr7 == MPU6050_ADDR_AD0_HIGH) &&
		  cfg->dlpf_cfg <= 6u && cfg->accel_range <= MPU6050_ACCEL_16G &&
		  cfg->gyro_range <= MPU6050_GYRO_2000DPS && cfg->normal_axis <= MPU6050_AXIS_Z &&
		  cfg->sample_rate_hz != 0u && cfg->max_overflow_restarts != 0u &&
		  cfg->irq_line < HAL_IRQ_COUNT && cfg->record_margin_ms != 0u &&
		  cfg->record_margin_ms <= 60000u;
	return ok ? FW_OK : FW_ERR_CONFIG;
}

int32_t mpu6050_init(struct mpu6050_dev *dev, const struct hal *hal, const struct mpu6050_config *cfg)
{
	if (dev == NULL || hal == NULL || cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	int32_t rc = config_check(cfg);
	if (rc != FW_OK) {
		return rc;
	}
	*dev = (struct mpu6050_dev){
		.hal = hal,
		.bus = {.hal = hal, .chip = "mpu6050", .instance = cfg->instance, .addr7 = cfg->addr7,
			.attempts = MPU6050_I2C_ATTEMPTS},
		.cfg = *cfg,
		.state = MPU6050_STATE_OFF,
		.fault = FW_OK,
	};
	return mpu6050_rate_compute(cfg->sample_rate_hz, cfg->dlpf_cfg, &dev->rate);
}

/* Step 1: identify the chip before touching anything, then reset it. */
static int32_t boot_begin(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us)
{
	uint8_t id = 0;
	int32_t rc = reg_read(dev, REG_WHO_AM_I, &id, 1u, "WHO_AM_I");
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	if (id != MPU6050_WHO_AM_I_VALUE) {
		(void)hal_logf(dev->hal, HAL_LOG_ERROR, "mpu6050[%u]@0x%02x: WHO_AM_I 0x%02x, expected 0x%02x",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, (uint32_t)id,
			       (uint32_t)MPU6050_WHO_AM_I_VALUE);
		return fault_enter(dev, FW_ERR_DEVICE_ID);
	}
	rc = reg_write(dev, REG_PWR_MGMT_1, PWR1_DEVICE_RESET, "PWR_MGMT_1");
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	dev->state = MPU6050_STATE_RESETTING;
	dev->wake_us = now_us + MPU6050_RESET_WAIT_US;
	*next_wake_us = dev->wake_us;
	return FW_ERR_BUSY;
}

/* Writes SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG in one burst and reads them back. */
static int32_t configure_sampling(struct mpu6050_dev *dev)
{
	const uint8_t want[4] = {
		(uint8_t)dev->rate.smplrt_div,
		dev->cfg.dlpf_cfg,
		(uint8_t)(dev->cfg.gyro_range << FS_SEL_SHIFT),
		(uint8_t)(dev->cfg.accel_range << FS_SEL_SHIFT),
	};
	uint8_t got[4] = {0};

	int32_t rc = regs_write(dev, REG_SMPLRT_DIV, want, 4u, "SMPLRT_DIV..ACCEL_CONFIG");
	if (rc == FW_OK) {
		rc = reg_read(dev, REG_SMPLRT_DIV, got, 4u, "SMPLRT_DIV..ACCEL_CONFIG");
	}
	if (rc != FW_OK) {
		return rc;
	}
	for (uint32_t i = 0; i < 4u; i++) {
		if (got[i] != want[i]) {
			(void)hal_logf(dev->hal, HAL_LOG_ERROR,
				       "mpu6050[%u]@0x%02x: register 0x%02x reads 0x%02x, wrote 0x%02x",
				       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7,
				       (uint32_t)(REG_SMPLRT_DIV + i), (uint32_t)got[i], (uint32_t)want[i]);
			return FW_ERR_DEVICE;
		}
	}
	return FW_OK;
}

/* INT is served from its interrupt; a board without the line only polls. */
static int32_t irq_line_enable(struct mpu6050_dev *dev)
{
	int32_t rc = hal_irq_line_enable(dev->hal, dev->cfg.irq_line, true);

	dev->irq_line_ok = rc == FW_OK;
	if (rc == FW_ERR_NOT_SUPPORTED) {
		return FW_OK;
	}
	if (rc != FW_OK) {
		(void)hal_logf(dev->hal, HAL_LOG_ERROR, "mpu6050[%u]@0x%02x: INT line enable failed (%d)",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, rc);
	}
	return rc;
}

/* Step 2, after the reset wait: the chip must be asleep with its reset values; wake it up. */
static int32_t boot_configure(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us)
{
	uint8_t pwr = 0;
	int32_t rc = reg_read(dev, REG_PWR_MGMT_1, &pwr, 1u, "PWR_MGMT_1");
	if (rc == FW_ERR_NACK && now_us < dev->wake_us + MPU6050_RESET_GRACE_US) {
		(void)hal_logf(dev->hal, HAL_LOG_INFO, "mpu6050[%u]@0x%02x: still in reset, asking again",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7);
		*next_wake_us = now_us + MPU6050_RESET_RETRY_US;
		return FW_ERR_BUSY;
	}
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	if (pwr != PWR1_RESET_VALUE) {
		(void)hal_logf(dev->hal, HAL_LOG_ERROR, "mpu6050[%u]@0x%02x: PWR_MGMT_1 0x%02x after reset, expected 0x40",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, (uint32_t)pwr);
		return fault_enter(dev, FW_ERR_DEVICE);
	}
	rc = reg_write(dev, REG_PWR_MGMT_1, PWR1_CLKSEL_PLL_XGYRO, "PWR_MGMT_1");
	if (rc == FW_OK) {
		rc = configure_sampling(dev);
	}
	if (rc == FW_OK) {
		rc = reg_write(dev, REG_INT_PIN_CFG, INT_PIN_CFG_LATCH, "INT_PIN_CFG");
	}
	if (rc == FW_OK) {
		rc = reg_write(dev, REG_INT_ENABLE, INT_FIFO_OFLOW, "INT_ENABLE");
	}
	if (rc == FW_OK) {
		rc = reg_write(dev, REG_USER_CTRL, 0u, "USER_CTRL");
	}
	if (rc == FW_OK) {
		rc = irq_line_enable(dev);
	}
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	dev->state = MPU6050_STATE_READY;
	(void)hal_logf(dev->hal, HAL_LOG_INFO, "mpu6050[%u]@0x%02x: ready, %u mHz (SMPLRT_DIV %u, DLPF_CFG %u)",
		       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, dev->rate.rate_mhz,
		       dev->rate.smplrt_div, (uint32_t)dev->cfg.dlpf_cfg);
	return FW_OK;
}

int32_t mpu6050_poll(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us)
{
	if (dev == NULL || next_wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*next_wake_us = HAL_WAKE_NEVER;
	switch (dev->state) {
	case MPU6050_STATE_OFF:
		return boot_begin(dev, now_us, next_wake_us);
	case MPU6050_STATE_RESETTING:
		if (now_us < dev->wake_us) {
			*next_wake_us = dev->wake_us;
			return FW_ERR_BUSY;
		}
		return boot_configure(dev, now_us, next_wake_us);
	case MPU6050_STATE_READY:
	case MPU6050_STATE_RECORDING:
	case MPU6050_STATE_STREAMING:
		return FW_OK;
	default:
		return dev->fault;
	}
}

/* ---- records ------------------------------------------------------------------------------------ */

/* FIFO off, reset, the stream selected, stale status cleared, FIFO on [RM 4.27]: FIFO_RESET
 * only acts while FIFO_EN is 0, so the reset and the enable are two writes. */
static int32_t fifo_restart_with(struct mpu6050_dev *dev, uint8_t fifo_en)
{
	uint8_t status = 0;
	int32_t rc = reg_write(dev, REG_USER_CTRL, USER_CTRL_FIFO_RESET, "USER_CTRL");
	if (rc == FW_OK) {
		rc = reg_write(dev, REG_FIFO_EN, fifo_en, "FIFO_EN");
	}
	if (rc == FW_OK) {
		rc = reg_read(dev, REG_INT_STATUS, &status, 1u, "INT_STATUS"); /* clear-on-read! */
	}
	if (rc == FW_OK) {
		rc = reg_write(dev, REG_USER_CTRL, USER_CTRL_FIFO_EN, "USER_CTRL");
	}
	return rc;
}

static int32_t fifo_restart(struct mpu6050_dev *dev)
{
	return fifo_restart_with(dev, FIFO_EN_ACCEL);
}

/* ---- sample 0's timestamp (see "When sample 0 was taken" in swarmfw/mpu6050.h) ------------ */

static bool stamp_armed(const struct mpu6050_record *rec)
{
	return rec->stamp == MPU6050_STAMP_WAITING || rec->stamp == MPU6050_STAMP_EDGE;
}

/* Without an edge, sample 0 lies in (start_us, start_us + period]: its middle is at most half
 * a period off. */
static void stamp_estimate(struct mpu6050_dev *dev)
{
	dev->rec.first_sample_us = dev->rec.start_us + dev->rate.period_us / 2u;
	dev->rec.stamp = MPU6050_STAMP_ESTIMATED;
}

/* Before the FIFO (re)starts: DATA_RDY on INT with the overflow, when INT reaches a line. The
 * FIFO restart's INT_STATUS read then clears whatever was pending. */
static int32_t stamp_arm(struct mpu6050_dev *dev, uint64_t now_us)
{
	dev->rec.start_us = now_us;
	dev->rec.stamp_busy = 0u;
	if (!dev->irq_line_ok) {
		stamp_estimate(dev);
		return FW_OK;
	}
	dev->rec.stamp = MPU6050_STAMP_WAITING;
	return reg_write(dev, REG_INT_ENABLE, INT_FIFO_OFLOW | INT_DATA_RDY, "INT_ENABLE");
}

static int32_t stamp_disarm(struct mpu6050_dev *dev)
{
	return reg_write(dev, REG_INT_ENABLE, INT_FIFO_OFLOW, "INT_ENABLE");
}

/* After a FIFO count read of `frames` (taken at or after now_us): which sample the edge was. A
 * read that may have straddled a sample asks for a poll half a period later. */
static void stamp_resolve(struct mpu6050_dev *dev, uint64_t now_us, uint32_t frames,
			  uint64_t *next_wake_us)
{
	struct mpu6050_record *rec = &dev->rec;
	uint64_t after_us = now_us;

	if (hal_clock_now_us(dev->hal, &after_us) != FW_OK || after_us < now_us) {
		after_us = now_us;
	}
	uint64_t before_us = now_us > rec->irq_us ? now_us : rec->irq_us;
	after_us = after_us > before_us ? after_us : before_us;
	int32_t rc = mpu6050_first_sample_resolve(rec->irq_us, before_us, after_us,
						  rec->filled + frames, dev->rate.period_us,
						  &rec->first_sample_us);
	if (rc == FW_ERR_BUSY) {
		rec->stamp_busy++;
		/* once the guard spans half a period every bracket holds a sample instant: trying
		 * again only costs a poll every half period for the rest of the record */
		bool hopeless = 2u * mpu6050_stamp_guard_us(after_us - rec->irq_us) >= dev->rate.period_us;
		if (hopeless || rec->stamp_busy >= MPU6050_STAMP_BUSY_MAX) {
			(void)hal_logf(dev->hal, HAL_LOG_WARNING,
				       "mpu6050[%u]@0x%02x: DATA_RDY edge not placed after %u count reads, first sample estimated",
				       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7,
				       (uint32_t)rec->stamp_busy);
			stamp_estimate(dev);
			return;
		}
	}
	if (rc == FW_OK) {
		rec->stamp = MPU6050_STAMP_EXACT;
	} else if (rc == FW_ERR_BUSY) {
		uint64_t again = after_us + dev->rate.period_us / 2u;
		*next_wake_us = again < *next_wake_us ? again : *next_wake_us;
	} else {
		(void)hal_logf(dev->hal, HAL_LOG_WARNING,
			       "mpu6050[%u]@0x%02x: DATA_RDY edge does not fit the FIFO count (%u), first sample estimated",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, rec->filled + frames);
		stamp_estimate(dev);
	}
}

static int32_t fifo_stop(struct mpu6050_dev *dev)
{
	int32_t rc = reg_write(dev, REG_USER_CTRL, 0u, "USER_CTRL");
	if (rc == FW_OK) {
		rc = reg_write(dev, REG_FIFO_EN, 0u, "FIFO_EN");
	}
	return rc;
}

int32_t mpu6050_record_start(struct mpu6050_dev *dev, int16_t *buf, uint32_t n_samples, uint64_t now_us)
{
	if (dev == NULL || buf == NULL || n_samples == 0u) {
		return FW_ERR_INVALID_ARG;
	}
	if (dev->state == MPU6050_STATE_FAULT) {
		return dev->fault;
	}
	if (dev->state == MPU6050_STATE_OFF || dev->state == MPU6050_STATE_RESETTING) {
		return FW_ERR_BUSY;
	}
	if (dev->state != MPU6050_STATE_READY) {
		return FW_ERR_STATE;
	}
	dev->rec = (struct mpu6050_record){.buf = buf, .n_samples = n_samples};
	int32_t rc = stamp_arm(dev, now_us);
	if (rc == FW_OK) {
		rc = fifo_restart(dev);
	}
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	dev->state = MPU6050_STATE_RECORDING;
	return FW_OK;
}

static uint64_t record_next_wake(const struct mpu6050_dev *dev, uint64_t now_us)
{
	uint32_t left = dev->rec.n_samples - dev->rec.filled;
	uint32_t frames = left < FIFO_MAX_FRAMES / 2u ? left : FIFO_MAX_FRAMES / 2u;
	return now_us + (uint64_t)frames * dev->rate.period_us;
}

static int32_t record_overflow(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us, uint32_t count)
{
	dev->rec.overflows++;
	dev->rec.restarts++;
	(void)hal_logf(dev->hal, HAL_LOG_WARNING,
		       "mpu6050[%u]@0x%02x: FIFO overflow (count %u), record restarted (%u)",
		       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, count, dev->rec.restarts);
	if (dev->rec.restarts > dev->cfg.max_overflow_restarts) {
		(void)fifo_stop(dev);
		return fault_enter(dev, FW_ERR_OVERFLOW);
	}
	int32_t rc = stamp_arm(dev, now_us);
	if (rc == FW_OK) {
		rc = fifo_restart(dev);
	}
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	dev->rec.filled = 0;
	dev->rec.run = 0;
	*next_wake_us = record_next_wake(dev, now_us);
	return FW_ERR_BUSY;
}

static int16_t be16(const uint8_t *p)
{
	int32_t v = ((int32_t)p[0] << 8) | p[1];
	return (int16_t)(v >= 32768 ? v - 65536 : v);
}

/* Stores the normal axis of `frames` FIFO frames from the scratch buffer; false when stuck. */
static bool record_store(struct mpu6050_dev *dev, uint32_t frames)
{
	struct mpu6050_record *rec = &dev->rec;

	for (uint32_t i = 0; i < frames; i++) {
		int16_t v = be16(&dev->scratch[i * MPU6050_FRAME_BYTES + 2u * dev->cfg.normal_axis]);
		rec->run = (rec->filled > 0u && v == rec->last) ? (uint16_t)(rec->run + 1u) : 1u;
		rec->last = v;
		rec->buf[rec->filled++] = v;
		if (dev->cfg.stuck_run_samples != 0u && rec->run >= dev->cfg.stuck_run_samples) {
			return false;
		}
	}
	return true;
}

/* Reads one burst of the backlog from FIFO_R_W. */
static int32_t record_drain(struct mpu6050_dev *dev)
{
	struct mpu6050_record *rec = &dev->rec;
	uint32_t chunk = rec->backlog < MPU6050_FIFO_CHUNK_FRAMES ? rec->backlog : MPU6050_FIFO_CHUNK_FRAMES;
	int32_t rc = reg_read(dev, REG_FIFO_R_W, dev->scratch, (uint16_t)(chunk * MPU6050_FRAME_BYTES),
			      "FIFO_R_W");

	if (rc != FW_OK) {
		return rc;
	}
	if (!record_store(dev, chunk)) {
		(void)hal_logf(dev->hal, HAL_LOG_ERROR, "mpu6050[%u]@0x%02x: output stuck at %d for %u samples",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7,
			       (int32_t)rec->last, (uint32_t)rec->run);
		return FW_ERR_DEVICE;
	}
	rec->backlog -= chunk;
	return FW_OK;
}

static int32_t record_finish(struct mpu6050_dev *dev)
{
	int32_t rc = FW_OK;

	if (stamp_armed(&dev->rec)) {
		rc = stamp_disarm(dev);
		if (rc != FW_OK) {
			return fault_enter(dev, rc);
		}
	}
	if (dev->rec.stamp != MPU6050_STAMP_EXACT && dev->rec.stamp != MPU6050_STAMP_ESTIMATED) {
		(void)hal_logf(dev->hal, HAL_LOG_INFO,
			       "mpu6050[%u]@0x%02x: no DATA_RDY edge placed, first sample estimated",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7);
		stamp_estimate(dev);
	}
	rc = fifo_stop(dev);
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	dev->state = MPU6050_STATE_READY;
	return FW_OK;
}

/* The FIFO as the driver knows it: the backlog, and what has arrived since the count. */
static bool record_fifo_past_half(const struct mpu6050_dev *dev, uint64_t now_us)
{
	uint64_t arrived = (now_us - dev->rec.count_us) / dev->rate.period_us;

	return dev->rec.backlog + arrived > FIFO_MAX_FRAMES / 2u;
}

/*
 * One burst per poll while the FIFO is at most half full: what FIFO_COUNT showed is read over
 * as many polls as it takes, each asking to be woken at once, so the interrupts and the other
 * work of the robot come in between. A poll that comes late (the FIFO past half) reads all
 * of it at once: a long step is better than a lost record. The FIFO only grows meanwhile,
 * and an overflow stays latched in INT_STATUS for the next count read, which then restarts
 * the record.
 */
static int32_t record_advance(struct mpu6050_dev *dev, uint64_t now_us, bool late,
			      uint64_t stamp_wake_us, uint64_t *next_wake_us)
{
	do {
		int32_t rc = record_drain(dev);
		if (rc != FW_OK) {
			return fault_enter(dev, rc);
		}
	} while (late && dev->rec.backlog > 0u);
	if (dev->rec.filled < dev->rec.n_samples) {
		uint64_t wake = now_us;
		if (dev->rec.backlog == 0u) {
			wake = record_next_wake(dev, dev->rec.count_us);
			if (dev->rec.stamp == MPU6050_STAMP_RESOLVING && stamp_wake_us == HAL_WAKE_NEVER) {
				/* The count that left sample 0 unplaced was read bursts ago: read another
				 * half a period on, as stamp_resolve() asks. */
				stamp_wake_us = now_us + dev->rate.period_us / 2u;
			}
		}
		*next_wake_us = stamp_wake_us < wake ? stamp_wake_us : wake;
		return FW_ERR_BUSY;
	}
	return record_finish(dev);
}

static int32_t record_poll(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us);

/* A record fills in n_samples periods from its (re)start: a quarter more plus the margin
 * covers late polls and the restarts' own time; past that, the chip is not delivering. */
static uint64_t record_deadline_us(const struct mpu6050_dev *dev)
{
	uint64_t span_us = (uint64_t)dev->rec.n_samples * dev->rate.period_us;

	return dev->rec.start_us + span_us + span_us / 4u + (uint64_t)dev->cfg.record_margin_ms * 1000u;
}

static int32_t record_timeout(struct mpu6050_dev *dev)
{
	(void)hal_logf(dev->hal, HAL_LOG_ERROR, "mpu6050[%u]@0x%02x: record not full in time (%u of %u samples)",
		       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, dev->rec.filled,
		       dev->rec.n_samples);
	(void)fifo_stop(dev);
	return fault_enter(dev, FW_ERR_TIMEOUT);
}

/* FIFO_COUNT 0 although two periods have passed since the FIFO (re)started or was last
 * counted: at least one frame should be there. A chip that lost power came back with its
 * reset values [RM 3]: PWR_MGMT_1 0x40, asleep, FIFO off; then nothing more will come. */
static int32_t record_check_alive(struct mpu6050_dev *dev, uint64_t now_us)
{
	uint64_t since_us = dev->rec.count_us > dev->rec.start_us ? dev->rec.count_us : dev->rec.start_us;
	uint8_t pwr = 0u;

	if (now_us < since_us + 2u * (uint64_t)dev->rate.period_us) {
		return FW_OK;
	}
	int32_t rc = reg_read(dev, REG_PWR_MGMT_1, &pwr, 1u, "PWR_MGMT_1");
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	if ((pwr & PWR1_SLEEP) != 0u) {
		(void)hal_logf(dev->hal, HAL_LOG_ERROR,
			       "mpu6050[%u]@0x%02x: FIFO empty and PWR_MGMT_1 0x%02x: the chip reset during the record",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, (uint32_t)pwr);
		return fault_enter(dev, FW_ERR_DEVICE);
	}
	return FW_OK;
}

int32_t mpu6050_record_poll(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us)
{
	int32_t rc = record_poll(dev, now_us, next_wake_us);

	if (rc == FW_ERR_BUSY && dev->state == MPU6050_STATE_RECORDING) {
		uint64_t deadline_us = record_deadline_us(dev) + 1u;
		*next_wake_us = deadline_us < *next_wake_us ? deadline_us : *next_wake_us;
	}
	return rc;
}

static int32_t record_poll(struct mpu6050_dev *dev, uint64_t now_us, uint64_t *next_wake_us)
{
	uint8_t status = 0;
	uint8_t count_be[2] = {0};

	if (dev == NULL || next_wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*next_wake_us = HAL_WAKE_NEVER;
	if (dev->state == MPU6050_STATE_FAULT) {
		return dev->fault;
	}
	if (dev->state != MPU6050_STATE_RECORDING) {
		return FW_ERR_STATE;
	}
	if (now_us > record_deadline_us(dev)) {
		return record_timeout(dev);
	}
	if (dev->rec.backlog > 0u && !record_fifo_past_half(dev, now_us)) {
		return record_advance(dev, now_us, false, HAL_WAKE_NEVER, next_wake_us);
	}
	int32_t rc = FW_OK;
	if (dev->rec.stamp == MPU6050_STAMP_EDGE) {
		/* The first sample's edge came: one interrupt per record, not one per sample. */
		rc = stamp_disarm(dev);
		dev->rec.stamp = MPU6050_STAMP_RESOLVING;
	}
	if (rc == FW_OK) {
		rc = reg_read(dev, REG_INT_STATUS, &status, 1u, "INT_STATUS"); /* clear-on-read! */
	}
	if (rc == FW_OK) {
		/* [RM 4.30]: read FIFO_COUNT_H first: it latches both bytes. */
		rc = reg_read(dev, REG_FIFO_COUNTH, count_be, 2u, "FIFO_COUNT");
	}
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	uint32_t count = ((uint32_t)count_be[0] << 8) | count_be[1];
	if (count > MPU6050_FIFO_BYTES) {
		(void)hal_logf(dev->hal, HAL_LOG_ERROR, "mpu6050[%u]@0x%02x: FIFO_COUNT %u exceeds the FIFO",
			       (uint32_t)dev->cfg.instance, (uint32_t)dev->cfg.addr7, count);
		return fault_enter(dev, FW_ERR_DEVICE);
	}
	if ((status & INT_FIFO_OFLOW) != 0u || count % MPU6050_FRAME_BYTES != 0u) {
		return record_overflow(dev, now_us, next_wake_us, count);
	}
	if (count == 0u) {
		rc = record_check_alive(dev, now_us);
		if (rc != FW_OK) {
			return rc;
		}
	}
	uint32_t frames = count / MPU6050_FRAME_BYTES;
	uint32_t left = dev->rec.n_samples - dev->rec.filled;
	uint64_t stamp_wake_us = HAL_WAKE_NEVER;
	if (dev->rec.stamp == MPU6050_STAMP_RESOLVING) {
		stamp_resolve(dev, now_us, frames, &stamp_wake_us);
	}
	dev->rec.backlog = frames < left ? frames : left;
	dev->rec.count_us = now_us;
	return record_advance(dev, now_us, frames > FIFO_MAX_FRAMES / 2u, stamp_wake_us, next_wake_us);
}

int32_t mpu6050_record_stop(struct mpu6050_dev *dev)
{
	if (dev == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (dev->state == MPU6050_STATE_FAULT) {
		return dev->fault;
	}
	if (dev->state != MPU6050_STATE_RECORDING && dev->state != MPU6050_STATE_STREAMING) {
		return FW_ERR_STATE;
	}
	int32_t rc = FW_OK;
	if (dev->state == MPU6050_STATE_RECORDING && stamp_armed(&dev->rec)) {
		rc = stamp_disarm(dev);
		dev->rec.stamp = MPU6050_STAMP_NONE;
	}
	if (rc == FW_OK) {
		rc = fifo_stop(dev);
	}
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	dev->state = MPU6050_STATE_READY;
	return FW_OK;
}

int32_t mpu6050_sample_read(struct mpu6050_dev *dev, struct mpu6050_sample *out)
{
	uint8_t raw[14];

	if (dev == NULL || out == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (dev->state == MPU6050_STATE_FAULT) {
		return dev->fault;
	}
	if (dev->state != MPU6050_STATE_READY && dev->state != MPU6050_STATE_RECORDING &&
	    dev->state != MPU6050_STATE_STREAMING) {
		return FW_ERR_STATE;
	}
	int32_t rc = reg_read(dev, REG_ACCEL_XOUT_H, raw, sizeof(raw), "ACCEL_XOUT_H..GYRO_ZOUT_L");
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	for (uint32_t i = 0; i < 3u; i++) {
		out->accel[i] = be16(&raw[2u * i]);
		out->gyro[i] = be16(&raw[8u + 2u * i]);
	}
	out->temp = be16(&raw[6]);
	return FW_OK;
}

/* ---- the gyro stream -------------------------------------------------------------------------- */

int32_t mpu6050_gyro_stream_start(struct mpu6050_dev *dev)
{
	if (dev == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (dev->state == MPU6050_STATE_FAULT) {
		return dev->fault;
	}
	if (dev->state == MPU6050_STATE_OFF || dev->state == MPU6050_STATE_RESETTING) {
		return FW_ERR_BUSY;
	}
	if (dev->state != MPU6050_STATE_READY) {
		return FW_ERR_STATE;
	}
	int32_t rc = fifo_restart_with(dev, FIFO_EN_ZG);
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	dev->state = MPU6050_STATE_STREAMING;
	return FW_OK;
}

int32_t mpu6050_gyro_stream_read(struct mpu6050_dev *dev, int32_t *sum_raw, uint32_t *count)
{
	uint8_t status = 0;
	uint8_t count_be[2] = {0};

	if (dev == NULL || sum_raw == NULL || count == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*sum_raw = 0;
	*count = 0u;
	if (dev->state == MPU6050_STATE_FAULT) {
		return dev->fault;
	}
	if (dev->state != MPU6050_STATE_STREAMING) {
		return FW_ERR_STATE;
	}
	int32_t rc = reg_read(dev, REG_INT_STATUS, &status, 1u, "INT_STATUS"); /* clear-on-read! */
	if (rc == FW_OK) {
		rc = reg_read(dev, REG_FIFO_COUNTH, count_be, 2u, "FIFO_COUNT");
	}
	if (rc != FW_OK) {
		return fault_enter(dev, rc);
	}
	uint32_t bytes = ((uint32_t)count_be[0] << 8) | count_be[1];
	if (bytes > MPU6050_FIFO_BYTES) {
		return fault_enter(dev, FW_ERR_DEVICE);
	}
	if ((status & INT_FIFO_OFLOW) != 0u || bytes % GYRO_FRAME_BYTES != 0u) {
		/* Samples were lost: the heading they carried is gone. Start over, say so. */
		rc = fifo_restart_with(dev, FIFO_EN_ZG);
		return rc == FW_OK ? FW_ERR_OVERFLOW : fault_enter(dev, rc);
	}
	uint32_t frames = bytes / GYRO_FRAME_BYTES;
	const uint32_t chunk_max = (uint32_t)sizeof(dev->scratch) / GYRO_FRAME_BYTES;
	while (frames > 0u) {
		uint32_t chunk = frames < chunk_max ? frames : chunk_max;
		rc = reg_read(dev, REG_FIFO_R_W, dev->scratch, (uint16_t)(chunk * GYRO_FRAME_BYTES), "FIFO_R_W");
		if (rc != FW_OK) {
			return fault_enter(dev, rc);
		}
		for (uint32_t i = 0; i < chunk; i++) {
			*sum_raw += be16(&dev->scratch[GYRO_FRAME_BYTES * i]);
		}
		*count += chunk;
		frames -= chunk;
	}
	return FW_OK;
}
