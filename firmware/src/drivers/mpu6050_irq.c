/*
 * MPU6050 interrupt: the INT edge that timestamps a record's sample 0 (see swarmfw/mpu6050.h,
 * "When sample 0 was taken"). The handler only records the edge; the bus work (disarming
 * DATA_RDY, the FIFO count) is record_poll's, in mpu6050.c. The resolution is pure integer
 * math, tested without a bus.
 */
#include "swarmfw/mpu6050.h"

#include <stddef.h>

#include "swarmfw/status.h"

int32_t mpu6050_irq(struct mpu6050_dev *dev, uint64_t irq_us)
{
	if (dev == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	/* An edge older than the record is a stale one (an interrupt of before the FIFO start). */
	if (dev->state == MPU6050_STATE_RECORDING && dev->rec.stamp == MPU6050_STAMP_WAITING &&
	    irq_us >= dev->rec.start_us) {
		dev->rec.irq_us = irq_us;
		dev->rec.stamp = MPU6050_STAMP_EDGE;
	}
	return FW_OK;
}

uint64_t mpu6050_stamp_guard_us(uint64_t elapsed_us)
{
	return MPU6050_STAMP_GUARD_US + (elapsed_us >> MPU6050_STAMP_GUARD_SHIFT);
}

int32_t mpu6050_first_sample_resolve(uint64_t irq_us, uint64_t before_us, uint64_t after_us,
				     uint32_t total, uint32_t period_us, uint64_t *first_us)
{
	if (first_us == NULL || period_us == 0u || before_us < irq_us || after_us < before_us) {
		return FW_ERR_INVALID_ARG;
	}
	uint64_t guard = mpu6050_stamp_guard_us(after_us - irq_us);
	uint64_t early = before_us - irq_us; /* the read's earliest possible instant, since the edge */
	early = early > guard ? early - guard : 0u;
	uint64_t late = after_us - irq_us + guard;
	/* Sample instants irq_us + j P with j P <= elapsed: floor(elapsed / P) + 1 of them (the
	 * edge's own sample is one: it was taken when the edge rose). */
	uint64_t m_early = early / period_us + 1u;
	uint64_t m_late = late / period_us + 1u;

	if (m_early != m_late) {
		return FW_ERR_BUSY;
	}
	int64_t offset = (int64_t)m_early - (int64_t)total;
	if (offset < -1 || offset > 1 || (offset < 0 && irq_us < period_us)) {
		return FW_ERR_DEVICE;
	}
	*first_us = offset >= 0 ? irq_us + (uint64_t)offset * period_us : irq_us - period_us;
	return FW_OK;
}
