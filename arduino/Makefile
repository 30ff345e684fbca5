# Arduino Mega 2560 motor firmware, its simavr harness and the host wire test.
# Plain make over Debian's arduino-core-avr (no IDE, no arduino-mk).
#   make            firmware build/navbot.{elf,hex}, build/mega_sim, build/test_wire
#   make help       all targets
# Quiet with -s (the setup script runs `make -s -C arduino all` every time);
# only a real rebuild prints anything (the firmware size).

ARDUINO_AVR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR    := $(ARDUINO_AVR)/cores/arduino
VARIANT_DIR := $(ARDUINO_AVR)/variants/mega
SKETCH_DIR  := navbot
BUILD       := build
VECTORS     ?= $(CURDIR)/../tests/data/rosserial_vectors.txt
PORT        ?= /dev/ttyACM0
UPLOAD_BAUD := 115200

AVR_CC   := avr-gcc
AVR_CXX  := avr-g++
# The LTO-aware ar: plain avr-ar cannot index LTO objects.
AVR_AR   := avr-gcc-ar
OBJCOPY  := avr-objcopy
AVR_SIZE := avr-size

MCU_FLAGS := -mmcu=atmega2560 -DF_CPU=16000000L -DARDUINO_AVR_MEGA2560 -DARDUINO_ARCH_AVR \
             -DARDUINO=10819
AVR_COMMON := $(MCU_FLAGS) -Os -flto -ffunction-sections -fdata-sections -MMD -MP \
              -I$(CORE_DIR) -I$(VARIANT_DIR)
AVR_CFLAGS   := $(AVR_COMMON) -std=gnu11
# -DDECIMAL_DIG: Debian bug, bookworm's core (WString.cpp) does not build with gcc-avr 5.4 otherwise.
AVR_CXXFLAGS := $(AVR_COMMON) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fpermissive \
                -DDECIMAL_DIG=__DECIMAL_DIG__
SKETCH_WARN  := -Wall -Wextra
AVR_LDFLAGS  := $(MCU_FLAGS) -Os -flto -fuse-linker-plugin -Wl,--gc-sections

# Mega 2560: 256 KiB flash minus the 8 KiB bootloader, 8 KiB SRAM.
FLASH_BYTES := 253952
RAM_BYTES   := 8192

HOST_CXX      ?= g++
HOST_CC       ?= gcc
HOST_CXXFLAGS := -std=c++11 -O0 -g -Wall -Wextra -Werror -fsanitize=address,undefined \
                 -fno-sanitize-recover=all \
                 -fno-omit-frame-pointer -I$(SKETCH_DIR)
SIM_CFLAGS    := -std=gnu11 -O2 -Wall -Wextra -I/usr/include/simavr -I$(SKETCH_DIR)
SIM_LIBS      := -lsimavr -lelf -lutil -lm

CORE_C   := $(wildcard $(CORE_DIR)/*.c)
CORE_CXX := $(wildcard $(CORE_DIR)/*.cpp)
CORE_S   := $(wildcard $(CORE_DIR)/*.S)
CORE_OBJ := $(patsubst $(CORE_DIR)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CXX) $(CORE_S))
SKETCH_CXX := $(wildcard $(SKETCH_DIR)/*.cpp)
SKETCH_OBJ := $(BUILD)/sketch/navbot.ino.o \
              $(patsubst $(SKETCH_DIR)/%,$(BUILD)/sketch/%.o,$(SKETCH_CXX))

# Short progress lines unless -s.
ifneq ($(findstring s,$(firstword -$(MAKEFLAGS))),)
  say := @true
else
  say := @echo
endif

.PHONY: all firmware size upload test clean help
all: firmware $(BUILD)/mega_sim $(BUILD)/test_wire  ## firmware + simulator + host test (default)

firmware: $(BUILD)/navbot.hex  ## build/navbot.elf and .hex (prints flash/RAM use when linked)

size: $(BUILD)/navbot.elf  ## print flash and RAM use
	@$(call print_size,$<)

upload: $(BUILD)/navbot.hex  ## flash a real Mega: make upload PORT=/dev/ttyACM0
	avrdude -c wiring -p m2560 -P $(PORT) -b $(UPLOAD_BAUD) -D -U flash:w:$<:i

test: $(BUILD)/test_wire  ## run the host wire test on tests/data/rosserial_vectors.txt
	$(BUILD)/test_wire $(VECTORS)

clean:  ## remove build/
	rm -rf $(BUILD)

help:  ## list the targets
	@grep -hE '^[a-z]+:.*##' $(firstword $(MAKEFILE_LIST)) | sed -E 's/:.*## */\t/' | expand -t 10

# flash = .text + .data (initialised data is stored in flash), RAM = .data + .bss
# (static RAM; the stack comes out of what is left).
define print_size
$(AVR_SIZE) -A $(1) | awk -v f=$(FLASH_BYTES) -v r=$(RAM_BYTES) \
  '$$1==".text"{t=$$2} $$1==".data"{d=$$2} $$1==".bss"{b=$$2} END{ \
   printf "navbot.elf: flash %d / %d bytes (%.1f%%), RAM %d / %d bytes (%.1f%%)\n", \
   t+d, f, 100*(t+d)/f, d+b, r, 100*(d+b)/r}'
endef

$(BUILD)/navbot.elf: $(SKETCH_OBJ) $(BUILD)/core.a
	$(say) "  LD      $@"
	@$(AVR_CC) $(AVR_LDFLAGS) -o $@ $(SKETCH_OBJ) $(BUILD)/core.a -lm
	@$(call print_size,$@)

$(BUILD)/navbot.hex: $(BUILD)/navbot.elf
	@$(OBJCOPY) -O ihex -R .eeprom $< $@

# An archive, not loose objects: only the members the sketch uses get linked,
# so Serial1..3 (their ISRs would keep them alive) and their buffers stay out.
$(BUILD)/core.a: $(CORE_OBJ)
	$(say) "  AR      $@"
	@rm -f $@ && $(AVR_AR) rcs $@ $^

$(BUILD)/core/%.c.o: $(CORE_DIR)/%.c Makefile | $(BUILD)/core
	$(say) "  CC      core/$*.c"
	@$(AVR_CC) $(AVR_CFLAGS) -c $< -o $@

$(BUILD)/core/%.cpp.o: $(CORE_DIR)/%.cpp Makefile | $(BUILD)/core
	$(say) "  CXX     core/$*.cpp"
	@$(AVR_CXX) $(AVR_CXXFLAGS) -c $< -o $@

$(BUILD)/core/%.S.o: $(CORE_DIR)/%.S Makefile | $(BUILD)/core
	$(say) "  AS      core/$*.S"
	@$(AVR_CC) $(AVR_COMMON) -x assembler-with-cpp -c $< -o $@

# The IDE prepends Arduino.h to the .ino; navbot.ino includes it itself, so
# compiling it as C++ is all the "preprocessing" it needs.
$(BUILD)/sketch/navbot.ino.o: $(SKETCH_DIR)/navbot.ino Makefile | $(BUILD)/sketch
	$(say) "  CXX     $<"
	@$(AVR_CXX) $(AVR_CXXFLAGS) $(SKETCH_WARN) -x c++ -c $< -o $@

$(BUILD)/sketch/%.cpp.o: $(SKETCH_DIR)/%.cpp Makefile | $(BUILD)/sketch
	$(say) "  CXX     $<"
	@$(AVR_CXX) $(AVR_CXXFLAGS) $(SKETCH_WARN) -c $< -o $@

# Host side: the simulator harness and the test built from the same wire.cpp.
$(BUILD)/mega_sim: sim/mega_sim.c $(SKETCH_DIR)/config.h Makefile | $(BUILD)
	$(say) "  HOSTCC  $@"
	@$(HOST_CC) $(SIM_CFLAGS) -o $@ $< $(SIM_LIBS)

$(BUILD)/test_wire: test/test_wire.cpp $(SKETCH_DIR)/wire.cpp $(SKETCH_DIR)/wire.h \
                    $(SKETCH_DIR)/config.h Makefile | $(BUILD)
	$(say) "  HOSTCXX $@"
	@$(HOST_CXX) $(HOST_CXXFLAGS) -o $@ test/test_wire.cpp $(SKETCH_DIR)/wire.cpp

$(BUILD) $(BUILD)/core $(BUILD)/sketch:
	@mkdir -p $@

-include $(wildcard $(BUILD)/core/*.d $(BUILD)/sketch/*.d)
