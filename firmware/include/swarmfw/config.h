/*
 * Compile-time budgets and capacities: the one place where the firmware's sizes are declared.
 *
 * The budget check (tools/budget.py) and the target linker script read the budgets below from
 * this header, and every statically sized buffer in the firmware is sized from a capacity here,
 * so the RAM report and these numbers cannot disagree.
 */
#ifndef SWARMFW_CONFIG_H
#define SWARMFW_CONFIG_H

/* SAMD21G18A: 256 KB flash of which the bootloader keeps the first 8 KB, 32 KB SRAM. */
#define FW_CHIP_FLASH_BYTES 262144
#define FW_CHIP_BOOTLOADER_BYTES 8192
#define FW_CHIP_RAM_BYTES 32768

/* Non-volatile storage: the last flash rows, kept out of the application region. 4 KB: the
 * inspect mission's calibration, the intact plate's mode table (swarmfw/prior_table.h: 3,216
 * bytes for the paper's plate), which the host writes there before the mission. */
#define FW_NVM_STORAGE_BYTES 4096

/* Budgets the `budget` target enforces (bytes). Flash: the application region, 256 KB less
 * the bootloader and the storage rows. Static RAM is .data + .bss; what it leaves of the
 * chip's SRAM is the stack. Plain integers: the linker script is preprocessed with these. */
#define FW_BUDGET_FLASH_BYTES 249856
#define FW_BUDGET_RAM_BYTES 28672

/* The linker refuses an image that leaves less than this for the stack: a hard floor under the
 * softer RAM budget above, so that a budget overrun is reported by the budget check. */
#define FW_STACK_MIN_BYTES 1024

/* Host build: the largest firmware instance the host may be asked to allocate. */
#define FW_INSTANCE_MAX_BYTES 65536

/* Longest log line, terminator included. */
#define FW_LOG_LINE_MAX 96

/* A position fix farther off the plate than this (mm, beyond any edge) is refused: the
 * robot cannot stand there (its body is 60 mm long), the reply is wrong. */
#define FW_FIX_MARGIN_MM 100

/* Radio packets the interrupt path can hold for the step (34 bytes each). The chip's own FIFO
 * holds 3, which back-to-back packets fill in about 1.5 ms. */
#define FW_RADIO_RING_PACKETS 8

/* ---- capacities of the on-board pipeline (window, FFT, bands, GP, arena) ---------------- */

/* Longest record the window accepts (samples). 8192 int16 samples are 16 KB: half the SRAM. */
#define DSP_RECORD_MAX_SAMPLES 8192

/* Real FFT lengths: powers of two in [DSP_FFT_MIN_SAMPLES, DSP_FFT_MAX_SAMPLES]. A record
 * that is not a power of two is windowed over its own length and zero-padded to the next one. */
#define DSP_FFT_MIN_SAMPLES 16
#define DSP_FFT_MAX_SAMPLES 8192

/* Quarter-wave sine table: sin(2*pi*k/DSP_TWIDDLE_TURN) for k = 0..DSP_TWIDDLE_TURN/4, Q15. */
#define DSP_TWIDDLE_TURN 8192
#define DSP_TWIDDLE_QUARTER_ENTRIES 2049

/* Frequency bands kept from each spectrum (the paper: 2 bands of 10 Hz). */
#define BANDS_MAX 4
#define BANDS_MAX_BINS_PER_BAND 256
#define BANDS_MAX_TOTAL_BINS 512

/* Gaussian process: training points kept for one posterior (the nearest ones), sample
 * positions within reach of one target selection, and candidate targets (s_t squared). */
#define GP_MAX_TRAIN 64
#define GP_MAX_NEAR_POINTS 256
#define GP_MAX_STEPS 10
#define GP_MAX_CANDIDATES 100

/* The explore mission's store of sample positions (its own and the ones it heard), int16 mm:
 * 4 bytes each. When full, a new position replaces the one farthest from the robot (see
 * swarmfw/sample_store.h). 512: five robots' 30 minutes (about 80 samples each) four times over. */
#define FW_SAMPLE_STORE_CAPACITY 512

/* Scratch arena shared by the FFT (an 8192-sample record in place) and the GP (its matrices).
 * They never run at the same time. 8-byte aligned. */
#define PIPELINE_ARENA_BYTES 16384

#endif /* SWARMFW_CONFIG_H */
