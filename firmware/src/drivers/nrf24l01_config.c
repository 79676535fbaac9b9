/*
 * nRF24L01 driver: configuration defaults and checks, time on air (pure, no bus). See swarmfw/nrf24l01.h.
 */
#include "drivers/nrf24l01_internal.h"

#include <string.h>

#include "swarmfw/status.h"

void nrf24l01_config_default(struct nrf24l01_config *cfg)
{
	if (cfg == NULL) {
		return;
	}
	*cfg = (struct nrf24l01_config){
		.instance = 0u,
		.spi_device = HAL_SPI_RADIO,
		.ce_pin = HAL_PIN_RADIO_CE,
		.irq_line = HAL_IRQ_RADIO,
		.channel = 76u,
		.data_rate = NRF24L01_RATE_1MBPS,
		.address_width = 5u,
		.crc_bytes = 2u,
		.retries = 5u,
		.dynamic_payload = 1u,
		.payload_width = NRF24L01_PAYLOAD_MAX_BYTES,
		.node_address = 1u,
		.broadcast_address = 0xFFu,
		.address_base = {0xA5u, 0x3Cu, 0x96u, 0x5Au},
		.retry_delay_us = 500u,
		.startup_us = NRF24L01_STARTUP_CRYSTAL_US,
		.check_period_us = 1000000u,
	};
}

static const char *config_bad_field(const struct nrf24l01_config *cfg)
{
	if (cfg->spi_device >= HAL_SPI_DEVICE_COUNT) {
		return "spi_device";
	}
	if (cfg->ce_pin >= HAL_PIN_COUNT) {
		return "ce_pin";
	}
	if (cfg->irq_line >= HAL_IRQ_COUNT) {
		return "irq_line";
	}
	if (cfg->channel > NRF24L01_CHANNEL_MAX) {
		return "channel";
	}
	if (cfg->data_rate > NRF24L01_RATE_2MBPS) {
		return "data_rate";
	}
	if (cfg->address_width < 3u || cfg->address_width > NRF24L01_ADDRESS_MAX_BYTES) {
		return "address_width";
	}
	if (cfg->crc_bytes < 1u || cfg->crc_bytes > 2u) {
		return "crc_bytes";
	}
	if (cfg->retries > NRF24L01_RETRIES_MAX) {
		return "retries";
	}
	if (cfg->dynamic_payload > 1u) {
		return "dynamic_payload";
	}
	if (cfg->payload_width < 1u || cfg->payload_width > NRF24L01_PAYLOAD_MAX_BYTES) {
		return "payload_width";
	}
	if (cfg->node_address == cfg->broadcast_address) {
		return "node_address";
	}
	if (cfg->retry_delay_us < NRF24L01_RETRY_DELAY_MIN_US ||
	    cfg->retry_delay_us > NRF24L01_RETRY_DELAY_MAX_US ||
	    cfg->retry_delay_us % NRF24L01_RETRY_DELAY_MIN_US != 0u) {
		return "retry_delay_us";
	}
	if (cfg->startup_us < STARTUP_MIN_US || cfg->startup_us > STARTUP_MAX_US) {
		return "startup_us";
	}
	return NULL;
}

int32_t nrf24l01_config_check(const struct nrf24l01_config *cfg, const char **bad_field)
{
	if (cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	const char *bad = config_bad_field(cfg);
	if (bad_field != NULL) {
		*bad_field = bad;
	}
	return bad == NULL ? FW_OK : FW_ERR_CONFIG;
}

/* PS+ §7.3: preamble 1 + address + 9-bit packet control field + payload + CRC. */
uint32_t nrf_air_time_of(const struct nrf24l01_config *cfg, uint32_t payload_bytes)
{
	uint32_t bits = 8u * (1u + cfg->address_width + payload_bytes + cfg->crc_bytes) + 9u;

	switch (cfg->data_rate) {
	case NRF24L01_RATE_250KBPS:
		return bits * 4u;
	case NRF24L01_RATE_2MBPS:
		return (bits + 1u) / 2u;
	default:
		return bits;
	}
}

int32_t nrf24l01_air_time_us(const struct nrf24l01_config *cfg, uint8_t payload_bytes,
			     uint32_t *air_us)
{
	if (cfg == NULL || air_us == NULL || payload_bytes > NRF24L01_PAYLOAD_MAX_BYTES) {
		return FW_ERR_INVALID_ARG;
	}
	if (config_bad_field(cfg) != NULL) {
		return FW_ERR_CONFIG;
	}
	*air_us = nrf_air_time_of(cfg, payload_bytes);
	return FW_OK;
}

