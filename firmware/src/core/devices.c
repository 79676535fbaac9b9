/* The robot's devices (see core/devices.h). */
#include "core/devices.h"

#include <stdatomic.h>
#include <stddef.h>

#include "port.h"
#include "swarmfw/status.h"

/* The base station answers at this address byte; 0xFF is the broadcast address. */
#define RADIO_BROADCAST_ADDRESS 0xFFu

static const char *const device_names[FW_DEVICE_COUNT] = {"imu", "tof", "radio"};

const char *fw_device_name(uint32_t device)
{
	return device < FW_DEVICE_COUNT ? device_names[device] : "?";
}

static void imu_config_of(const struct fw_config *cfg, struct mpu6050_config *out)
{
	mpu6050_config_default(out);
	out->sample_rate_hz = cfg->imu.sample_rate_hz;
	out->dlpf_cfg = (uint8_t)cfg->imu.dlpf_cfg;
	out->accel_range = (uint8_t)cfg->imu.accel_range;
	out->normal_axis = MPU6050_AXIS_Z;
}

static void radio_config_of(const struct fw_config *cfg, struct nrf24l01_config *out)
{
	nrf24l01_config_default(out);
	out->channel = (uint8_t)cfg->radio.channel;
	out->data_rate = (uint8_t)cfg->radio.data_rate;
	out->retries = (uint8_t)cfg->radio.retries;
	/* Robots' ARDs differ by a step of 250 us (robot id % 4): two unicasts that collided
	 * would otherwise collide again at every auto-retransmit, ARD after ARD. */
	uint32_t ard_us = cfg->radio.retry_delay_us + NRF24L01_RETRY_DELAY_MIN_US * (cfg->robot_id % 4u);
	out->retry_delay_us = (uint16_t)(ard_us <= NRF24L01_RETRY_DELAY_MAX_US ? ard_us
									 : cfg->radio.retry_delay_us);
	out->node_address = (uint8_t)cfg->robot_id;
	out->broadcast_address = RADIO_BROADCAST_ADDRESS;
}

int32_t fw_devices_init(struct fw_devices *d, const struct hal *hal, const struct fw_config *cfg)
{
	struct mpu6050_config imu_cfg;
	struct tof_array_config tof_cfg;

	if (d == NULL || hal == NULL || cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*d = (struct fw_devices){.radio_wake_us = FW_WAKE_NEVER, .tof_wake_us = 0u};
	imu_config_of(cfg, &imu_cfg);
	radio_config_of(cfg, &d->radio_cfg);
	tof_array_config_default(&tof_cfg);
	if (cfg->navigation.tof_budget_ms != 0u) {
		/* a longer budget: fewer, more accurate ranges; the array's deadlines follow it */
		const uint32_t budget_us = cfg->navigation.tof_budget_ms * 1000u;
		tof_cfg.timing_budget_us = budget_us;
		tof_cfg.result_timeout_us = budget_us + 2u * budget_us / 3u + 34000u;
		tof_cfg.stale_after_us = budget_us + budget_us / 2u + 34000u;
	}
	int32_t rc = mpu6050_init(&d->imu, hal, &imu_cfg);
	if (rc == FW_OK) {
		rc = tof_array_init(&d->tof, hal, &tof_cfg);
	}
	if (rc == FW_OK) {
		rc = nrf24l01_config_check(&d->radio_cfg, NULL);
	}
	d->hal = hal; /* the radio handle is made by nrf24l01_init() at the first step */
	return rc;
}

void fw_devices_fail(struct fw_devices *d, uint32_t device, int32_t status)
{
	uint32_t key = port_irq_save();

	if ((d->failed & (1u << device)) == 0u) {
		d->failed |= 1u << device;
		d->fault[device] = status;
	}
	port_irq_restore(key);
}

static bool is_failed(const struct fw_devices *d, uint32_t device)
{
	return (d->failed & (1u << device)) != 0u;
}

static uint64_t earliest(uint64_t a, uint64_t b)
{
	return a < b ? a : b;
}

bool fw_devices_imu_ready(const struct fw_devices *d)
{
	return d->imu.state == MPU6050_STATE_READY || d->imu.state == MPU6050_STATE_RECORDING ||
	       d->imu.state == MPU6050_STATE_STREAMING;
}

/* The MPU6050 boots by itself; records belong to the mission. */
static void imu_service(struct fw_devices *d, uint64_t now_us, uint64_t *wake_us)
{
	uint64_t wake = FW_WAKE_NEVER;

	if (is_failed(d, FW_DEVICE_IMU) || fw_devices_imu_ready(d)) {
		return;
	}
	int32_t rc = mpu6050_poll(&d->imu, now_us, &wake);
	if (rc == FW_ERR_BUSY) {
		*wake_us = earliest(*wake_us, wake);
	} else if (rc != FW_OK) {
		fw_devices_fail(d, FW_DEVICE_IMU, rc);
	}
}

/* One sensor of three failing already means no full collision avoidance: the array counts as
 * failed (degraded) with that sensor's status, and the others go on ranging. The array is
 * polled when it asked to be, and when one of its lines fired. */
static void tof_service(struct fw_devices *d, uint64_t now_us, uint32_t irq_bits, uint64_t *wake_us)
{
	const uint32_t lines = (1u << HAL_IRQ_TOF0) | (1u << HAL_IRQ_TOF1) | (1u << HAL_IRQ_TOF2);
	uint64_t wake = FW_WAKE_NEVER;
	bool changed = false;

	if (d->tof_dead) {
		return;
	}
	if ((d->tof.ranging_on != 0u) != d->tof_ranging) {
		(void)tof_array_ranging_set(&d->tof, d->tof_ranging);
		changed = true;
	}
	if (now_us < d->tof_wake_us && (irq_bits & lines) == 0u && !changed) {
		*wake_us = earliest(*wake_us, d->tof_wake_us);
		return;
	}
	int32_t rc = tof_array_poll(&d->tof, now_us, &wake);
	if (rc != FW_OK && rc != FW_ERR_BUSY) {
		fw_devices_fail(d, FW_DEVICE_TOF, rc);
		d->tof_dead = true; /* no sensor left, or the XSHUT pins cannot be driven */
		return;
	}
	for (uint32_t i = 0; i < TOF_ARRAY_COUNT; i++) {
		if (d->tof.sensor[i].state == TOF_SENSOR_FAULT) {
			fw_devices_fail(d, FW_DEVICE_TOF, d->tof.sensor[i].fault);
		}
	}
	d->tof_wake_us = wake;
	*wake_us = earliest(*wake_us, wake);
}

void fw_devices_tof_isr(struct fw_devices *d, uint8_t index, uint64_t now_us)
{
	if (!d->tof_dead) {
		(void)tof_array_irq(&d->tof, index, now_us);
	}
}

static void ring_push(struct fw_devices *d, const struct nrf24l01_packet *pkt, uint64_t rx_us)
{
	struct fw_packet_ring *r = &d->rx;
	uint8_t next = (uint8_t)((r->head + 1u) % FW_RADIO_RING_PACKETS);

	d->rx_packets++;
	if (next == r->tail) {
		r->overflows++;
		return;
	}
	r->pkt[r->head].pkt = *pkt;
	r->pkt[r->head].rx_us = rx_us;
	/* the slot is written before the head says it is there (a compiler fence: one core, and
	 * the consumer only runs between interrupts) */
	atomic_signal_fence(memory_order_release);
	r->head = next;
}

bool fw_devices_packet_take(struct fw_devices *d, struct fw_rx_packet *out)
{
	struct fw_packet_ring *r = &d->rx;

	uint8_t tail = r->tail;

	if (tail == r->head) {
		return false;
	}
	atomic_signal_fence(memory_order_acquire); /* the slot is read after the head that shows it */
	*out = r->pkt[tail];
	/* ...and read out before the tail gives it back to the ISR, which may fill it at once: the
	 * copy must not be moved after the store (volatile orders only the volatile accesses) */
	atomic_signal_fence(memory_order_release);
	r->tail = (uint8_t)((tail + 1u) % FW_RADIO_RING_PACKETS);
	return true;
}

void fw_devices_radio_isr(struct fw_devices *d, uint64_t now_us)
{
	struct nrf24l01_packet pkts[NRF24L01_FIFO_DEPTH];
	uint8_t count = 0u;

	if (!d->radio_started || is_failed(d, FW_DEVICE_RADIO)) {
		return;
	}
	int32_t rc = nrf24l01_isr_drain(&d->radio, now_us, pkts, NRF24L01_FIFO_DEPTH, &count);
	for (uint8_t i = 0; i < count; i++) {
		ring_push(d, &pkts[i], now_us);
	}
	if (rc != FW_OK && rc != FW_ERR_STATE) {
		fw_devices_fail(d, FW_DEVICE_RADIO, rc);
	}
}

/* The step's share of the radio: start-up, sends finishing, what the ISR left, CONFIG checks.
 * Interrupts are masked around it: the ISR must not start an SPI transaction inside one of
 * the step's (on the host the section is empty: interrupts only come between calls). */
static void radio_service(struct fw_devices *d, uint64_t now_us, uint32_t irq_bits,
			  uint64_t *wake_us)
{
	struct nrf24l01_packet pkts[NRF24L01_FIFO_DEPTH];
	struct nrf24l01_events events;
	uint64_t wake = FW_WAKE_NEVER;
	int32_t rc;

	if (is_failed(d, FW_DEVICE_RADIO)) {
		return;
	}
	uint32_t key = port_irq_save();
	if (!d->radio_started) {
		rc = nrf24l01_init(&d->radio, d->hal, &d->radio_cfg, now_us, &wake);
		d->radio_started = rc == FW_OK;
		d->radio_wake_us = wake;
	} else if ((irq_bits & (1u << HAL_IRQ_RADIO)) != 0u || now_us >= d->radio_wake_us) {
		if ((irq_bits & (1u << HAL_IRQ_RADIO)) != 0u) {
			(void)nrf24l01_irq_handle(&d->radio, now_us);
		}
		rc = nrf24l01_poll(&d->radio, now_us, pkts, NRF24L01_FIFO_DEPTH, &events, &wake);
		for (uint8_t i = 0; rc == FW_OK && i < events.rx_count; i++) {
			ring_push(d, &pkts[i], now_us);
		}
		if (rc == FW_OK && events.tx_finished != 0u) {
			d->tx_finished = true;
			d->tx_status = events.tx_status;
		}
		d->radio_wake_us = wake;
	} else {
		rc = FW_OK;
	}
	port_irq_restore(key);
	if (rc != FW_OK) {
		fw_devices_fail(d, FW_DEVICE_RADIO, rc);
		return;
	}
	*wake_us = earliest(*wake_us, d->radio_wake_us);
}

bool fw_devices_radio_idle(const struct fw_devices *d)
{
	return d->radio_started && !is_failed(d, FW_DEVICE_RADIO) &&
	       d->radio.state == NRF24L01_STATE_RX && !d->tx_finished;
}

int32_t fw_devices_radio_carrier(struct fw_devices *d, uint64_t now_us, bool *busy,
				 uint64_t *ready_us)
{
	*busy = false;
	*ready_us = now_us;
	if (!fw_devices_radio_idle(d)) {
		return FW_ERR_STATE;
	}
	uint32_t key = port_irq_save();
	int32_t rc = nrf24l01_carrier_get(&d->radio, now_us, busy, ready_us);
	port_irq_restore(key);
	if (rc != FW_OK && rc != FW_ERR_BUSY) {
		fw_devices_fail(d, FW_DEVICE_RADIO, rc);
	}
	return rc;
}

int32_t fw_devices_radio_send(struct fw_devices *d, uint8_t dest, bool ack, const uint8_t *data,
			      uint8_t len, uint64_t now_us)
{
	uint64_t wake = FW_WAKE_NEVER;

	if (!fw_devices_radio_idle(d)) {
		return FW_ERR_BUSY;
	}
	uint32_t key = port_irq_save();
	int32_t rc = ack ? nrf24l01_send_unicast(&d->radio, dest, data, len, now_us, &wake)
			 : nrf24l01_send_broadcast(&d->radio, data, len, now_us, &wake);
	port_irq_restore(key);
	if (rc != FW_OK) {
		fw_devices_fail(d, FW_DEVICE_RADIO, rc);
		return rc;
	}
	d->radio_wake_us = earliest(d->radio_wake_us, wake);
	return FW_OK;
}

int32_t fw_devices_service(struct fw_devices *d, uint64_t now_us, uint32_t irq_bits,
			   uint64_t *wake_us)
{
	if (d == NULL || wake_us == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	radio_service(d, now_us, irq_bits, wake_us);
	imu_service(d, now_us, wake_us);
	tof_service(d, now_us, irq_bits, wake_us);
	return FW_OK;
}
