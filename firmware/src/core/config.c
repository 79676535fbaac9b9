/* Defaults and range checks of struct fw_config: the one place that says what is valid. */
#include "swarmfw/fw.h"

#include <stddef.h>
#include <string.h>

#include "missions/inspect.h"
#include "missions/listen.h"
#include "swarmfw/damage_map.h"
#include "swarmfw/config.h"
#include "swarmfw/fft.h"
#include "swarmfw/link.h"
#include "swarmfw/mpu6050.h"
#include "swarmfw/nrf24l01.h"
#include "swarmfw/status.h"


/* The paper's choices (§IV-A, §V-III): 400 Hz for 15 s, bands of 10 Hz around 17 and 90 Hz. */
void fw_config_default(struct fw_config *cfg)
{
	if (cfg == NULL) {
		return;
	}
	*cfg = (struct fw_config){
		.robot_id = 0,
		.swarm_size = 1u,
		.mission = FW_MISSION_LISTEN,
		.heartbeat = {.period_us = 1000000u, .log = 0u, .limit = 0u},
		.imu = {.sample_rate_hz = 400u, .dlpf_cfg = 1u, .accel_range = MPU6050_ACCEL_2G,
			.record_duration_ms = 15000u},
		.bands = {.count = 2u, .centre_mhz = {17000u, 90000u}, .width_mhz = {10000u, 10000u}},
		.radio = {.channel = 76u, .data_rate = NRF24L01_RATE_1MBPS, .retries = 5u,
			  .retry_delay_us = 500u, .repair = LINK_REPAIR_NACK, .repeat_count = 2u,
			  .listen_before_talk = 1u},
		.listen = {.rounds = 3u, .first_record_ms = 3000u,
			   .period_ms = 16000u, .timeout_ms = 10000u, .share_slot_ms = 500u},
		/* Table I's kernels, l halved, sigma_n / sigma_v at least 0.2 (docs/estimation.md) */
		.inspect = {.kernels = {104.4f, 0.245f, 4.82e-5f, 40.51f, 0.149f, 4.56e-5f},
			    .length_factor = 0.5f, .noise_floor = 0.2f, .theta_z = 2.0f,
			    .explore_ms = 300000u, .first_ms = 3000u, .slot_ms = 16000u,
			    .share_ms = 2000u, .tile_reach_mm = 300u,
			    .estimator = FW_ESTIMATOR_REFERENCE, .combine = DAMAGE_COMBINE_SUM,
			    .tile_cells = 10u, .tile_points = 64u},
	};
}

static int32_t config_field_bad(const char **bad_field, const char *name)
{
	if (bad_field != NULL) {
		*bad_field = name;
	}
	return FW_ERR_CONFIG;
}

static int32_t heartbeat_check(const struct fw_heartbeat_config *hb, const char **bad_field)
{
	if (hb->period_us < 1000u || hb->period_us > 60000000u) {
		return config_field_bad(bad_field, "heartbeat.period_us");
	}
	if (hb->log > 1u) {
		return config_field_bad(bad_field, "heartbeat.log");
	}
	return FW_OK;
}

static int32_t imu_check(const struct fw_imu_config *imu, struct mpu6050_rate *rate,
			 const char **bad_field)
{
	if (imu->sample_rate_hz < 4u || imu->sample_rate_hz > 8000u) {
		return config_field_bad(bad_field, "imu.sample_rate_hz");
	}
	if (imu->dlpf_cfg > 6u) { /* 7 is reserved [RM 4.3] */
		return config_field_bad(bad_field, "imu.dlpf_cfg");
	}
	if (imu->accel_range > MPU6050_ACCEL_16G) {
		return config_field_bad(bad_field, "imu.accel_range");
	}
	if (mpu6050_rate_compute(imu->sample_rate_hz, (uint8_t)imu->dlpf_cfg, rate) != FW_OK) {
		return config_field_bad(bad_field, "imu.sample_rate_hz");
	}
	return FW_OK;
}

/* The record must fit the pipeline's largest FFT at the real sample rate. */
static int32_t record_check(const struct fw_config *cfg, const struct mpu6050_rate *rate,
			    const char **bad_field)
{
	uint32_t samples = fw_record_samples(cfg, rate);

	if (cfg->imu.record_duration_ms == 0u || samples < DSP_FFT_MIN_SAMPLES ||
	    samples > DSP_RECORD_MAX_SAMPLES) {
		return config_field_bad(bad_field, "imu.record_duration_ms");
	}
	return FW_OK;
}

/* Every band lies inside 0..Nyquist of the rate the IMU really runs at, and the plan the
 * missions will make exists: each band at least one bin, at most BANDS_MAX_BINS_PER_BAND. */
static int32_t bands_check(const struct fw_config *cfg, const struct mpu6050_rate *rate,
			   const char **bad_field)
{
	const struct fw_bands_config *b = &cfg->bands;
	struct bands_plan plan;
	uint32_t nfft = 0;

	if (b->count < 1u || b->count > BANDS_MAX) {
		return config_field_bad(bad_field, "bands.count");
	}
	for (uint32_t i = 0; i < b->count; i++) {
		if (b->centre_mhz[i] == 0u) {
			return config_field_bad(bad_field, "bands.centre_mhz");
		}
		if (b->width_mhz[i] == 0u || b->width_mhz[i] / 2u > b->centre_mhz[i]) {
			return config_field_bad(bad_field, "bands.width_mhz");
		}
		uint64_t top_mhz = (uint64_t)b->centre_mhz[i] + b->width_mhz[i] / 2u;
		if (2u * top_mhz >= rate->rate_mhz) {
			return config_field_bad(bad_field, "bands.centre_mhz");
		}
	}
	if (fw_bands_plan_make(cfg, rate, &plan, &nfft) != FW_OK) {
		return config_field_bad(bad_field, "bands.width_mhz");
	}
	return FW_OK;
}

/* The radio driver judges its own fields; its names are mapped onto the configuration's. */
static int32_t radio_check(const struct fw_config *cfg, const char **bad_field)
{
	static const struct {
		const char *driver;
		const char *config;
	} names[] = {
		{"channel", "radio.channel"},
		{"data_rate", "radio.data_rate"},
		{"retries", "radio.retries"},
		{"retry_delay_us", "radio.retry_delay_us"},
	};
	const struct fw_radio_config *r = &cfg->radio;
	struct nrf24l01_config radio;
	const char *bad = NULL;

	/* Wider than the driver's fields: refused before they are narrowed. */
	if (r->channel > 0xFFu) {
		return config_field_bad(bad_field, "radio.channel");
	}
	if (r->data_rate > 0xFFu) {
		return config_field_bad(bad_field, "radio.data_rate");
	}
	if (r->retries > 0xFFu) {
		return config_field_bad(bad_field, "radio.retries");
	}
	if (r->retry_delay_us > 0xFFFFu) {
		return config_field_bad(bad_field, "radio.retry_delay_us");
	}
	nrf24l01_config_default(&radio);
	radio.channel = (uint8_t)r->channel;
	radio.data_rate = (uint8_t)r->data_rate;
	radio.retries = (uint8_t)r->retries;
	radio.retry_delay_us = (uint16_t)r->retry_delay_us;
	if (nrf24l01_config_check(&radio, &bad) == FW_OK) {
		return FW_OK;
	}
	for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++) {
		if (bad != NULL && strcmp(bad, names[i].driver) == 0) {
			return config_field_bad(bad_field, names[i].config);
		}
	}
	return config_field_bad(bad_field, "radio");
}

static int32_t link_check(const struct fw_radio_config *r, const char **bad_field)
{
	struct link_config link;

	if (r->repair > LINK_REPAIR_NACK) {
		return config_field_bad(bad_field, "radio.repair");
	}
	link_config_default(&link);
	link.repeat_count = (uint8_t)(r->repeat_count > 0xFFu ? 0u : r->repeat_count);
	if (link_config_check(&link, NULL) != FW_OK) {
		return config_field_bad(bad_field, "radio.repeat_count");
	}
	if (r->listen_before_talk > 1u) {
		return config_field_bad(bad_field, "radio.listen_before_talk");
	}
	return FW_OK;
}

/* A listen round must have room for its record and its processing before the next begins. */
#define LISTEN_PROCESSING_MARGIN_MS 500u

static int32_t listen_check(const struct fw_config *cfg, const char **bad_field)
{
	const struct fw_listen_config *l = &cfg->listen;

	if (l->rounds < 1u || l->rounds > FW_LISTEN_ROUNDS_MAX) {
		return config_field_bad(bad_field, "listen.rounds");
	}
	if (l->first_record_ms > 3600000u) {
		return config_field_bad(bad_field, "listen.first_record_ms");
	}
	if (l->period_ms > 3600000u ||
	    l->period_ms < cfg->imu.record_duration_ms + LISTEN_PROCESSING_MARGIN_MS) {
		return config_field_bad(bad_field, "listen.period_ms");
	}
	if (l->timeout_ms > 3600000u) {
		return config_field_bad(bad_field, "listen.timeout_ms");
	}
	if (l->share_slot_ms > 60000u) {
		return config_field_bad(bad_field, "listen.share_slot_ms");
	}
	return FW_OK;
}

/* The inspect mission: a reference robot (robot 0) and at least one rover; a GP that the
 * damage map takes (damage_config_check); slots that hold a record. */
static int32_t inspect_check(const struct fw_config *cfg, const char **bad_field)
{
	const struct fw_inspect_config *c = &cfg->inspect;

	if (c->estimator >= FW_ESTIMATOR_COUNT) {
		return config_field_bad(bad_field, "inspect.estimator");
	}
	if (cfg->mission != FW_MISSION_INSPECT) {
		return FW_OK; /* the rest depends on the record and the bands: checked when used */
	}
	if (cfg->swarm_size < 2u) {
		return config_field_bad(bad_field, "swarm_size"); /* robot 0 is the reference */
	}
	if (c->slot_ms < cfg->imu.record_duration_ms + LISTEN_PROCESSING_MARGIN_MS) {
		return config_field_bad(bad_field, "inspect.slot_ms");
	}
	if (c->share_ms < 100u) {
		return config_field_bad(bad_field, "inspect.share_ms");
	}
	if (c->explore_ms > 86400000u) {
		return config_field_bad(bad_field, "inspect.explore_ms");
	}
	if (!(c->length_factor > 0.0f && c->length_factor <= 10.0f)) {
		return config_field_bad(bad_field, "inspect.length_factor");
	}
	if (!(c->noise_floor >= 0.0f && c->noise_floor <= 16.0f)) {
		return config_field_bad(bad_field, "inspect.noise_floor");
	}
	for (uint32_t m = 0; m < cfg->bands.count && m < BANDS_MAX; m++) {
		const float *k = &c->kernels[3u * m];
		if (!(k[0] > 0.0f && k[0] < 1e30f && k[1] > 0.0f && k[1] < 1e3f && k[2] > 0.0f &&
		      k[2] < 1e30f)) {
			return config_field_bad(bad_field, "inspect.kernels");
		}
	}
	struct damage_config dc;
	fw_inspect_damage_config(cfg, &dc);
	const char *bad = NULL;
	if (damage_config_check(&dc, &bad) != FW_OK) {
		if (bad != NULL && strcmp(bad, "length_um") == 0) {
			return config_field_bad(bad_field, "inspect.kernels");
		}
		if (bad != NULL && strcmp(bad, "noise_ratio") == 0) {
			return config_field_bad(bad_field, "inspect.noise_floor");
		}
		if (bad != NULL && strcmp(bad, "combine") == 0) {
			return config_field_bad(bad_field, "inspect.combine");
		}
		if (bad != NULL && strcmp(bad, "theta_z") == 0) {
			return config_field_bad(bad_field, "inspect.theta_z");
		}
		if (bad != NULL && strcmp(bad, "tile_cells") == 0) {
			return config_field_bad(bad_field, "inspect.tile_cells");
		}
		if (bad != NULL && strcmp(bad, "tile_reach_um") == 0) {
			return config_field_bad(bad_field, "inspect.tile_reach_mm");
		}
		return config_field_bad(bad_field, "inspect.tile_points");
	}
	return FW_OK;
}

int32_t fw_config_check(const struct fw_config *cfg, const char **bad_field)
{
	struct mpu6050_rate rate;

	if (cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (cfg->swarm_size < 1u || cfg->swarm_size > FW_SWARM_MAX) {
		return config_field_bad(bad_field, "swarm_size");
	}
	if (cfg->robot_id >= cfg->swarm_size) {
		return config_field_bad(bad_field, "robot_id");
	}
	if (cfg->mission >= FW_MISSION_COUNT) {
		return config_field_bad(bad_field, "mission");
	}
	int32_t rc = heartbeat_check(&cfg->heartbeat, bad_field);
	if (rc == FW_OK) {
		rc = imu_check(&cfg->imu, &rate, bad_field);
	}
	if (rc == FW_OK) {
		rc = record_check(cfg, &rate, bad_field);
	}
	if (rc == FW_OK) {
		rc = bands_check(cfg, &rate, bad_field);
	}
	if (rc == FW_OK) {
		rc = radio_check(cfg, bad_field);
	}
	if (rc == FW_OK) {
		rc = link_check(&cfg->radio, bad_field);
	}
	if (rc == FW_OK) {
		rc = listen_check(cfg, bad_field);
	}
	if (rc == FW_OK) {
		rc = inspect_check(cfg, bad_field);
	}
	if (rc == FW_OK && bad_field != NULL) {
		*bad_field = NULL;
	}
	return rc;
}
