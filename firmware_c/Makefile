# firmware_c/Makefile - builds of the firmware C (other parts extend this file later).
#
#   make host            static library for the host: $(BUILD_DIR)/host/libfw.a
#   make host-sanitized  the file drivers with ASan + UBSan: $(BUILD_DIR)/asan/mlp_driver
#                        (usage: mlp_driver IN.bin OUT.bin; int16 inputs in, int32 outputs out)
#                        and $(BUILD_DIR)/asan/ctrl_driver (the controller ISR, see
#                        tools/ctrl_driver.c; `make ctrl-sanitized` builds only this one)
#   make cortex-m4       objects for Cortex-M4: $(BUILD_DIR)/m4/*.o (arm-none-eabi-gcc)
#   make avr             objects for a 16-bit-int target: $(BUILD_DIR)/avr/*.o (avr-gcc; the
#                        emulated run is verify/avr.py)
#
# GEN_DIR holds the generated <prefix>_weights.{h,c} (pirlhfi export); MODEL_PREFIX names the
# model the driver runs (<prefix>_model). Every build is warning-free under WARN.

CC ?= gcc
ARM_CC ?= arm-none-eabi-gcc
AVR_CC ?= avr-gcc
BUILD_DIR ?= build
GEN_DIR ?= generated
MODEL_PREFIX ?= actor

CSTD := -std=c99
WARN := -Wall -Wextra -Wpedantic -Wconversion -Werror
INC := -Iinclude -I$(GEN_DIR)
HOST_FLAGS := $(CSTD) $(WARN) -O2 $(INC)
ASAN_FLAGS := $(CSTD) $(WARN) -O1 -g -fno-omit-frame-pointer \
              -fsanitize=address,undefined -fno-sanitize-recover=all $(INC)
M4_FLAGS := $(CSTD) $(WARN) -O2 -mcpu=cortex-m4 -mthumb -ffunction-sections -fdata-sections $(INC)
AVR_FLAGS := $(CSTD) $(WARN) -O2 -mmcu=atmega1284 $(INC)

# the controller ISR (fw_ctrl_step and its blocks; Python twins in sim/fw_ref/)
CTRL_SRCS := src/fw_qmath.c src/fw_pi.c src/fw_bpf.c src/fw_carrier.c src/fw_demod.c \
             src/fw_observer.c src/fw_transforms.c src/fw_svpwm.c src/fw_vh_law.c \
             src/fw_cordic.c src/fw_startup.c src/fw_emf.c src/fw_handover.c \
             src/fw_lockloss.c src/fw_sqdemod.c src/fw_fault.c src/fw_ctrl.c
SRCS := $(CTRL_SRCS) src/fw_mlp.c $(wildcard $(GEN_DIR)/*_weights.c)
HDRS := $(wildcard include/*.h) $(wildcard $(GEN_DIR)/*_weights.h)
NAMES := $(notdir $(SRCS:.c=))

.PHONY: host host-sanitized ctrl-sanitized cortex-m4 avr clean

host: $(BUILD_DIR)/host/libfw.a
host-sanitized: $(BUILD_DIR)/asan/mlp_driver $(BUILD_DIR)/asan/ctrl_driver
ctrl-sanitized: $(BUILD_DIR)/asan/ctrl_driver
cortex-m4: $(NAMES:%=$(BUILD_DIR)/m4/%.o)
avr: $(NAMES:%=$(BUILD_DIR)/avr/%.o) $(BUILD_DIR)/avr/fw_mlp_dsp.o

vpath %.c src $(GEN_DIR)

$(BUILD_DIR)/host/%.o: %.c $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(HOST_FLAGS) -c $< -o $@

$(BUILD_DIR)/host/libfw.a: $(NAMES:%=$(BUILD_DIR)/host/%.o)
	$(AR) rcs $@ $^

$(BUILD_DIR)/asan/mlp_driver: tools/mlp_driver.c $(SRCS) $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(ASAN_FLAGS) -DFW_MLP_MODEL=$(MODEL_PREFIX)_model tools/mlp_driver.c $(SRCS) -o $@

# the controller driver runs the generated $(MODEL_PREFIX)_model as its actor when GEN_DIR has it
ACTOR_SRC := $(wildcard $(GEN_DIR)/$(MODEL_PREFIX)_weights.c)
DRIVER_DEFS := $(if $(ACTOR_SRC),-DFW_MLP_MODEL=$(MODEL_PREFIX)_model)
$(BUILD_DIR)/asan/ctrl_driver: tools/ctrl_driver.c $(CTRL_SRCS) src/fw_mlp.c $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(ASAN_FLAGS) $(DRIVER_DEFS) tools/ctrl_driver.c $(CTRL_SRCS) src/fw_mlp.c \
	    $(ACTOR_SRC) -o $@

$(BUILD_DIR)/m4/%.o: %.c $(HDRS)
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M4_FLAGS) -c $< -o $@

$(BUILD_DIR)/avr/%.o: %.c $(HDRS)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_FLAGS) -c $< -o $@

clean:
	rm -rf $(BUILD_DIR)

# ---- cortex-m4-image: the processor-in-the-loop image (verify/pil.py builds the same) ----
#   make cortex-m4-image  the Cortex-M4 objects + port/startup_pil.c linked with
#                         port/cortex_m4.ld into $(BUILD_DIR)/m4/pil.elf (no HAL, no libc);
#                         prints flash (text + data) and RAM (data + bss) per object.
# No --gc-sections: the emulator harness calls functions that nothing in the image references.
ARM_SIZE ?= arm-none-eabi-size
M4_LDFLAGS := -mcpu=cortex-m4 -mthumb -nostdlib -T port/cortex_m4.ld

.PHONY: cortex-m4-image
cortex-m4-image: $(BUILD_DIR)/m4/pil.elf

$(BUILD_DIR)/m4/startup_pil.o: port/startup_pil.c
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M4_FLAGS) -ffreestanding -c $< -o $@

$(BUILD_DIR)/m4/pil.elf: $(NAMES:%=$(BUILD_DIR)/m4/%.o) $(BUILD_DIR)/m4/startup_pil.o \
                         port/cortex_m4.ld
	$(ARM_CC) $(M4_LDFLAGS) $(filter %.o,$^) -lgcc -o $@
	$(ARM_SIZE) -B $(filter %.o,$^) $@
