/*
 * Interrupt lines recorded by fw_irq() for the next step: one pending bit per line.
 *
 * An ISR sets a bit, the step takes them all; both are read-modify-writes of one word, which
 * an interrupt (or, on the target, a higher-priority one) must not tear, so both run in a
 * critical section (port_irq_save()).
 */
#ifndef SWARMFW_CORE_IRQ_H
#define SWARMFW_CORE_IRQ_H

#include <stdint.h>

#include "swarmfw/hal.h"

struct fw_irq_pending {
	volatile uint32_t bits;                  /* bit n: line n fired since the last take */
	volatile uint64_t last_us[HAL_IRQ_COUNT]; /* when each line last fired */
};

/* Records that `line` (< HAL_IRQ_COUNT) fired at `now_us`. */
void fw_irq_pending_set(struct fw_irq_pending *p, uint8_t line, uint64_t now_us);

/* Returns the lines that fired since the last call and clears them, in one critical section. */
uint32_t fw_irq_pending_take(struct fw_irq_pending *p);

/* When `line` (< HAL_IRQ_COUNT) last fired, read in a critical section (a 64-bit read is two
 * loads on the Cortex-M0+, which an interrupt could tear). */
uint64_t fw_irq_last_us(const struct fw_irq_pending *p, uint8_t line);

#endif /* SWARMFW_CORE_IRQ_H */
