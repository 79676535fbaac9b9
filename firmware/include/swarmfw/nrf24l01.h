/*
 * nRF24L01(+) radio driver: point-to-point packets with auto-ack, broadcast without ack.
 *
 * Addressing. Every radio of the swarm shares the upper address bytes (`address_base`); the
 * lowest byte names the radio. Pipe 1 listens to this radio's own address (`node_address`),
 * pipe 2 to the shared broadcast address (`broadcast_address`): the chip gives P2..P5 the
 * upper bytes of P1, which is why the base is shared. Pipe 0 is only enabled while an acked
 * packet is in flight, set to the destination's address to receive the ACK on (the chip takes
 * ACKs on pipe 0 only).
 *
 * Half duplex. The radio listens (RX, CE high) whenever it is not sending. A send leaves RX,
 * sends one packet and comes back to RX; packets arriving meanwhile are lost, as on the chip.
 *
 * Never blocks. Waits become wake-up times: nrf24l01_init() returns the time the oscillator
 * has started (Tpd2stby), a send returns the time its outcome should be known. The IRQ
 * handler only records the event; nrf24l01_poll() does the bus work: it reads STATUS, finishes
 * a send (TX_DS / MAX_RT), clears the flags and drains the RX FIFO into the caller's packets.
 *
 * Faults. Every SPI transfer's status is checked and logged in one line naming the instance.
 * Configuration writes are read back; a chip that answers with 0xFF / 0x00, does not take
 * writes, loses its configuration (brown-out: CONFIG no longer reads as written) or returns
 * an impossible STATUS puts the driver in its fault state with FW_ERR_DEVICE. Once faulted,
 * every call returns the fault status (nrf24l01_fault_get() tells it) until nrf24l01_init().
 *
 * Chip variant: written for the nRF24L01+; on an nRF24L01 the driver sends ACTIVATE 0x73 if
 * FEATURE does not take a write, and 250 kbps is refused with FW_ERR_NOT_SUPPORTED.
 */
#ifndef SWARMFW_NRF24L01_H
#define SWARMFW_NRF24L01_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/hal.h"

#define NRF24L01_PAYLOAD_MAX_BYTES 32 /* largest payload of one packet */
#define NRF24L01_FIFO_DEPTH 3         /* TX and RX FIFOs hold three payloads each */
#define NRF24L01_ADDRESS_MAX_BYTES 5
#define NRF24L01_BASE_BYTES 4          /* size of address_base (only width - 1 used) */
#define NRF24L01_CHANNEL_MAX 125       /* RF channel: 2400 + channel MHz */
#define NRF24L01_RETRIES_MAX 15        /* ARC: auto retransmits after the first attempt */
#define NRF24L01_RETRY_DELAY_MIN_US 250 /* ARD, in steps of 250 us */
#define NRF24L01_RETRY_DELAY_MAX_US 4000
#define NRF24L01_STARTUP_CRYSTAL_US 1500 /* Tpd2stby with the crystal oscillator */
#define NRF24L01_SETTLE_US 130           /* Tstby2a: standby to RX or TX, and turnaround */
#define NRF24L01_RPD_VALID_US 170        /* Tstby2a + Tdelay_AGC: RPD valid in RX (PS+ §6.4) */
#define NRF24L01_PIPE_UNICAST 1          /* pipe of packets sent to node_address */
#define NRF24L01_PIPE_BROADCAST 2        /* pipe of packets sent to broadcast_address */

enum nrf24l01_data_rate {
	NRF24L01_RATE_250KBPS = 0, /* nRF24L01+ only */
	NRF24L01_RATE_1MBPS = 1,
	NRF24L01_RATE_2MBPS = 2,
};

enum nrf24l01_state {
	NRF24L01_STATE_OFF = 0,      /* not initialised */
	NRF24L01_STATE_STARTING = 1, /* powered up, oscillator starting (Tpd2stby) */
	NRF24L01_STATE_RX = 2,       /* listening; a send may start */
	NRF24L01_STATE_TX = 3,       /* one packet in flight */
	NRF24L01_STATE_FAULT = 4,    /* stopped; nrf24l01_fault_get() says why */
};

/* Run-time configuration. nrf24l01_config_default() fills the defaults shown. */
struct nrf24l01_config {
	uint8_t instance;          /* names the radio in log lines (default 0) */
	uint8_t spi_device;        /* enum hal_spi_device (HAL_SPI_RADIO) */
	uint8_t ce_pin;            /* enum hal_pin (HAL_PIN_RADIO_CE) */
	uint8_t irq_line;          /* enum hal_irq_line (HAL_IRQ_RADIO) */
	uint8_t channel;           /* 0..125 (76) */
	uint8_t data_rate;         /* enum nrf24l01_data_rate (NRF24L01_RATE_1MBPS) */
	uint8_t address_width;     /* bytes on air, 3..5 (5) */
	uint8_t crc_bytes;         /* 1 or 2 (2) */
	uint8_t retries;           /* ARC, 0..15 (5): an acked send makes 1 + retries attempts */
	uint8_t dynamic_payload;   /* 1: packets carry their length (1); 0: static payload_width */
	uint8_t payload_width;     /* static width 1..32 (32); shorter sends are zero-padded */
	uint8_t node_address;      /* this radio's address byte (1); != broadcast_address */
	uint8_t broadcast_address; /* address byte of broadcasts (0xFF) */
	uint8_t address_base[NRF24L01_BASE_BYTES]; /* address bytes 1..width-1 ({0xA5,0x3C,0x96,0x5A}) */
	uint16_t retry_delay_us;   /* ARD, 250..4000 in steps of 250 (500) */
	uint32_t startup_us;       /* power-up wait, >= 150 (NRF24L01_STARTUP_CRYSTAL_US) */
	uint32_t check_period_us;  /* CONFIG re-read period while listening, to detect a
				    * brown-out; 0: only before each send (1000000: a step of
				    * its own each time on an otherwise idle robot) */
};

/* One received packet. */
struct nrf24l01_packet {
	uint8_t pipe; /* NRF24L01_PIPE_UNICAST or NRF24L01_PIPE_BROADCAST */
	uint8_t len;  /* payload bytes, 1..32 */
	uint8_t data[NRF24L01_PAYLOAD_MAX_BYTES];
};

/* What one nrf24l01_poll() call did. */
struct nrf24l01_events {
	uint8_t rx_count;       /* packets written to the caller's array */
	uint8_t rx_more;        /* 1: the chip holds more packets than fitted; poll again now */
	uint8_t rx_dropped;     /* packets flushed because the chip reported an invalid width */
	uint8_t tx_finished;    /* 1: the send in flight finished; tx_status says how */
	int32_t tx_status;      /* FW_OK: sent (and acked if it asked for it); FW_ERR_TIMEOUT: no
				 * ack after 1 + retries attempts (MAX_RT) */
	uint8_t tx_retransmits; /* retransmissions of the finished send (ARC_CNT) */
};

struct nrf24l01_stats {
	uint32_t tx_ok;           /* sends finished with FW_OK */
	uint32_t tx_failed;       /* acked sends that got no ack (MAX_RT) */
	uint32_t retransmits;     /* sum of ARC_CNT over finished sends */
	uint32_t rx_packets;      /* packets handed to the caller */
	uint32_t rx_dropped;      /* RX FIFO flushes for an invalid payload width */
	uint32_t spi_transfers;   /* SPI transactions issued */
	uint32_t config_checks;   /* CONFIG read-backs that found the configuration intact */
};

/* The device handle. The caller owns it; only the nrf24l01_* functions touch its fields. */
struct nrf24l01_dev {
	const struct hal *hal;
	struct nrf24l01_config cfg;
	uint32_t state;        /* enum nrf24l01_state */
	int32_t fault;         /* status that caused NRF24L01_STATE_FAULT, else FW_OK */
	uint8_t config_reg;    /* CONFIG value last written: the expected read-back */
	uint8_t irq_pending;   /* set by nrf24l01_irq_handle(), cleared by nrf24l01_poll() */
	uint8_t tx_acked;      /* the send in flight asked for an ack */
	uint32_t tx_attempt_us; /* TX: air time + ACK wait of one attempt */
	uint64_t ready_us;     /* STARTING: when the oscillator has started */
	uint64_t tx_check_us;  /* TX: next time to look at STATUS without an interrupt */
	uint64_t tx_deadline_us; /* TX: the chip must have finished by then */
	uint64_t next_check_us; /* RX: next CONFIG read-back */
	uint64_t rx_period_us;  /* RX: when the current receive period began (CE high) */
	uint32_t rx_period_packets; /* stats.rx_packets when it began */
	struct nrf24l01_stats stats;
};

void nrf24l01_config_default(struct nrf24l01_config *cfg);

/* Checks every field. Returns FW_OK, FW_ERR_CONFIG for a field out of range (logged nowhere:
 * *bad_field, if not NULL, names it), FW_ERR_INVALID_ARG for a NULL `cfg`. */
int32_t nrf24l01_config_check(const struct nrf24l01_config *cfg, const char **bad_field);

/*
 * Configures the chip and powers it up. Does not wait: *next_wake_us is the time the
 * oscillator has started (now + startup_us); call nrf24l01_poll() then, which puts the radio
 * in RX. Returns FW_OK; FW_ERR_INVALID_ARG (NULL), FW_ERR_CONFIG (nrf24l01_config_check),
 * FW_ERR_DEVICE (no chip answers, or a register does not read back as written),
 * FW_ERR_NOT_SUPPORTED (250 kbps on an nRF24L01), or the HAL's SPI/GPIO status. After
 * FW_ERR_INVALID_ARG / FW_ERR_CONFIG the handle is NRF24L01_STATE_OFF (nothing touched);
 * after a chip or bus failure it is in NRF24L01_STATE_FAULT with CE low.
 */
int32_t nrf24l01_init(struct nrf24l01_dev *dev, const struct hal *hal,
		      const struct nrf24l01_config *cfg, uint64_t now_us, uint64_t *next_wake_us);

/* Records that the radio's IRQ line fired. No bus access: safe from an ISR. Returns FW_OK or
 * FW_ERR_INVALID_ARG. */
int32_t nrf24l01_irq_handle(struct nrf24l01_dev *dev, uint64_t now_us);

/*
 * The interrupt path: what cannot wait for the step. Reads STATUS and moves every payload of
 * the 3-deep RX FIFO into `rx` (at most `capacity`; *count says how many), clearing RX_DR, so
 * a burst of packets is not lost while the main loop computes. TX_DS and MAX_RT are left for
 * nrf24l01_poll() (the call also records the interrupt as nrf24l01_irq_handle() does).
 * Call it from the radio's ISR only when no other SPI transaction can be in progress (the
 * robot masks interrupts around its own radio calls). Returns FW_OK; FW_ERR_STATE unless the
 * radio is in RX or TX; FW_ERR_INVALID_ARG; the fault status (the driver is then faulted).
 */
int32_t nrf24l01_isr_drain(struct nrf24l01_dev *dev, uint64_t now_us, struct nrf24l01_packet *rx,
			   uint8_t capacity, uint8_t *count);

/*
 * Listen before talk: *carrier = RPD, a signal above -64 dBm on the channel (PS+ §6.4). RPD
 * is live only in a receive period in which no packet has been received yet, and only after
 * Tstby2a + Tdelay_AGC = 170 us of it: "the RPD status is latched when a valid packet is
 * received" and stays so until the period ends. So when the driver has taken a packet since
 * the period began, it ends the period (CE low, then high: a new one starts after RX
 * settling) and returns FW_ERR_BUSY with *ready_us, when to ask again; also while the period
 * is younger than 170 us. FW_OK: *carrier is valid. FW_ERR_STATE unless in RX; a bus failure
 * faults the driver.
 */
int32_t nrf24l01_carrier_get(struct nrf24l01_dev *dev, uint64_t now_us, bool *carrier,
			     uint64_t *ready_us);

/*
 * Does the radio work due at `now_us`: finishes the start-up, finishes a send when the chip
 * reports it (or its deadline passes), drains up to `rx_capacity` received packets into `rx`
 * (which may be NULL when `rx_capacity` is 0), and re-reads CONFIG when check_period_us has
 * passed. Touches the bus only when the IRQ line is active, an IRQ was recorded, or a time is
 * due (without an IRQ line, i.e. irq_line_read unsupported, it reads STATUS on every call).
 * `events` is filled (may be NULL); *next_wake_us is when to call again (HAL_WAKE_NEVER:
 * only an interrupt).
 * Returns FW_OK; FW_ERR_STATE before init; FW_ERR_DEVICE when the chip lost its configuration,
 * returned an impossible STATUS or never finished a send; a HAL status for a bus failure. Any
 * failure but FW_ERR_STATE / FW_ERR_INVALID_ARG leaves the driver in its fault state.
 */
int32_t nrf24l01_poll(struct nrf24l01_dev *dev, uint64_t now_us, struct nrf24l01_packet *rx,
		      uint8_t rx_capacity, struct nrf24l01_events *events,
		      uint64_t *next_wake_us);

/*
 * Sends `len` bytes to the radio whose address byte is `dest_node`, asking for an ack (the
 * chip retransmits up to `retries` times). The outcome comes from a later nrf24l01_poll()
 * (events.tx_finished); *next_wake_us is when to poll if no interrupt comes first.
 * Returns FW_OK (started); FW_ERR_INVALID_ARG for a NULL payload, len 0 or len > 32 (or > the
 * static payload_width); FW_ERR_BUSY while starting up or while a send is in flight;
 * FW_ERR_STATE before init; FW_ERR_DEVICE if CONFIG does not read back (brown-out); the HAL's
 * status for a bus failure.
 */
int32_t nrf24l01_send_unicast(struct nrf24l01_dev *dev, uint8_t dest_node, const uint8_t *payload,
			      uint16_t len, uint64_t now_us, uint64_t *next_wake_us);

/* Sends `len` bytes to broadcast_address without ack (W_TX_PAYLOAD_NOACK): every listening
 * radio may get it, none acknowledges. Same returns as nrf24l01_send_unicast(). */
int32_t nrf24l01_send_broadcast(struct nrf24l01_dev *dev, const uint8_t *payload, uint16_t len,
				uint64_t now_us, uint64_t *next_wake_us);

/* The driver's state (enum nrf24l01_state) and, in NRF24L01_STATE_FAULT, its cause. */
int32_t nrf24l01_state_get(const struct nrf24l01_dev *dev, uint32_t *state);
int32_t nrf24l01_fault_get(const struct nrf24l01_dev *dev, int32_t *fault);
int32_t nrf24l01_stats_get(const struct nrf24l01_dev *dev, struct nrf24l01_stats *stats);

/*
 * Time on air of one packet of `payload_bytes` with this configuration, in us (rounded up):
 * (8 * (1 + address_width + payload + crc) + 9) / data rate. Returns FW_OK, or
 * FW_ERR_INVALID_ARG / FW_ERR_CONFIG. Pure arithmetic, no bus.
 */
int32_t nrf24l01_air_time_us(const struct nrf24l01_config *cfg, uint8_t payload_bytes,
			     uint32_t *air_us);

#endif /* SWARMFW_NRF24L01_H */
