/* Pending interrupt lines (see core/irq.h). */
#include "core/irq.h"

#include "port.h"

void fw_irq_pending_set(struct fw_irq_pending *p, uint8_t line, uint64_t now_us)
{
	uint32_t key = port_irq_save();

	p->bits |= 1u << line;
	p->last_us[line] = now_us;
	port_irq_restore(key);
}

uint32_t fw_irq_pending_take(struct fw_irq_pending *p)
{
	uint32_t key = port_irq_save();
	uint32_t bits = p->bits;

	p->bits = 0u;
	port_irq_restore(key);
	return bits;
}

uint64_t fw_irq_last_us(const struct fw_irq_pending *p, uint8_t line)
{
	uint32_t key = port_irq_save();
	uint64_t t = p->last_us[line];

	port_irq_restore(key);
	return t;
}
