/*
 * The robot's devices: the MPU6050, the three VL53L0X and the nRF24L01, owned by the robot
 * whatever its mission, booted at its first step and watched from then on.
 *
 * A device that fails is not the end of the robot: the current phase's needs decide
 * (core/fw.c). The radio's interrupt path lands here too: fw_irq() drains the chip's 3-deep
 * RX FIFO into a RAM ring that the steps empty.
 */
#ifndef SWARMFW_CORE_DEVICES_H
#define SWARMFW_CORE_DEVICES_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/config.h"
#include "swarmfw/fw.h"
#include "swarmfw/mpu6050.h"
#include "swarmfw/nrf24l01.h"
#include "swarmfw/tof_array.h"

/* A packet the radio delivered, and when (the local time of the interrupt that took it). */
struct fw_rx_packet {
	struct nrf24l01_packet pkt;
	uint64_t rx_us;
};

/* Packets the interrupt path took from the radio and no step has handled yet. Single producer
 * (the ISR writes `head`), single consumer (the step writes `tail`): each index is one byte,
 * written by one side only, so neither needs a lock. */
struct fw_packet_ring {
	struct fw_rx_packet pkt[FW_RADIO_RING_PACKETS];
	volatile uint8_t head;
	volatile uint8_t tail;
	volatile uint32_t overflows; /* packets dropped because the ring was full */
};

struct fw_devices {
	const struct hal *hal;
	struct mpu6050_dev imu;
	struct tof_array tof;
	struct nrf24l01_dev radio;
	struct nrf24l01_config radio_cfg;
	struct fw_packet_ring rx;
	uint32_t failed;              /* FW_DEVICE_x bits of devices that have failed */
	int32_t fault[FW_DEVICE_COUNT]; /* the failure of each, FW_OK if none */
	uint32_t rx_packets;          /* packets taken from the radio, both paths */
	bool radio_started;
	bool tx_finished;             /* the radio finished a send: tx_status says how */
	int32_t tx_status;
	bool tof_ranging;             /* a phase wants ranges (the array boots regardless) */
	bool tof_dead;                /* no sensor left: the array is not polled any more */
	uint64_t radio_wake_us;
	uint64_t tof_wake_us;
};

/* Prepares every device from the robot's configuration; no bus traffic. */
int32_t fw_devices_init(struct fw_devices *d, const struct hal *hal, const struct fw_config *cfg);

/*
 * Serves every device at `now_us`: boots them, keeps the radio listening and empties its FIFO
 * into the ring, reads the ToF sensors that are due. `irq_bits` are the pending interrupt
 * lines the step took. Lowers *wake_us to the earliest time a device wants service. A device
 * that fails is marked in d->failed (with its status in d->fault) and left alone from then on;
 * the call itself returns FW_OK unless an argument is wrong.
 */
int32_t fw_devices_service(struct fw_devices *d, uint64_t now_us, uint32_t irq_bits,
			   uint64_t *wake_us);

/* Marks `device` failed with `status`; the first failure's status is the one kept. The mark
 * is a read-modify-write of d->failed that the radio's interrupt path makes too, so it runs
 * with interrupts masked (port_irq_save()): a step's mark and an ISR's cannot lose each other. */
void fw_devices_fail(struct fw_devices *d, uint32_t device, int32_t status);

/* The interrupt path of the radio line: RX FIFO into the ring. */
void fw_devices_radio_isr(struct fw_devices *d, uint64_t now_us);

/* The interrupt path of ToF sensor `index`'s line: recorded for the next poll. */
void fw_devices_tof_isr(struct fw_devices *d, uint8_t index, uint64_t now_us);

/* The oldest packet of the ring into *out; false when the ring is empty. */
bool fw_devices_packet_take(struct fw_devices *d, struct fw_rx_packet *out);

/* True when the radio listens and can start a send. */
bool fw_devices_radio_idle(const struct fw_devices *d);

/* Listen before talk: *busy when the radio hears another transmitter (RPD). FW_ERR_BUSY with
 * *ready_us while the detector is not valid yet (nrf24l01_carrier_get). A failure marks the
 * radio failed. */
int32_t fw_devices_radio_carrier(struct fw_devices *d, uint64_t now_us, bool *busy,
				 uint64_t *ready_us);

/*
 * Sends one packet: unicast with auto-ack to `dest` when `ack`, else broadcast. Interrupts are
 * masked around the SPI transactions. Returns FW_OK, FW_ERR_BUSY when the radio is not idle,
 * or a failure (the radio is then marked failed).
 */
int32_t fw_devices_radio_send(struct fw_devices *d, uint8_t dest, bool ack, const uint8_t *data,
			      uint8_t len, uint64_t now_us);

/* True once the IMU is configured and can record. */
bool fw_devices_imu_ready(const struct fw_devices *d);

/* Name of a device for log lines ("imu", "tof", "radio"). */
const char *fw_device_name(uint32_t device);

#endif /* SWARMFW_CORE_DEVICES_H */
