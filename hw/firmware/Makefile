# Tilting-pad firmware (ATmega328P, Arduino Uno) and its simavr harness.
#
#   make                  firmware: $(BUILD)/pad.elf, $(BUILD)/pad.hex, size report
#   make sim              the firmware-in-the-loop harness $(BUILD)/padsim (needs libsimavr-dev)
#   make flash PORT=/dev/ttyACM0   program an Uno through its bootloader (avrdude)
#
# BUILD defaults to ./build (gitignored); the Rust tests pass their own.
BUILD ?= build
MCU = atmega328p
F_CPU = 16000000UL
CC_AVR ?= avr-gcc
OBJCOPY ?= avr-objcopy
SIZE ?= avr-size
CFLAGS_AVR = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=c11 -Wall -Wextra -Werror \
	-ffunction-sections -fdata-sections
LDFLAGS_AVR = -Wl,--gc-sections
SOURCES = main.c pad.c protocol.c
HEADERS = calibration.h pad.h protocol.h
HOSTCC ?= cc
SIMAVR_CFLAGS := $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIMAVR_LIBS := $(shell pkg-config --libs simavr 2>/dev/null || echo -lsimavr) -lutil

.PHONY: all sim flash clean size
all: $(BUILD)/pad.hex size

$(BUILD)/pad.elf: $(SOURCES) $(HEADERS) | $(BUILD)
	$(CC_AVR) $(CFLAGS_AVR) $(LDFLAGS_AVR) -o $@ $(SOURCES)

$(BUILD)/pad.hex: $(BUILD)/pad.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

size: $(BUILD)/pad.elf
	$(SIZE) --format=avr --mcu=$(MCU) $< 2>/dev/null || $(SIZE) $<

sim: $(BUILD)/padsim $(BUILD)/pad.elf

$(BUILD)/padsim: sim/padsim.c | $(BUILD)
	$(HOSTCC) -O2 -std=gnu11 -Wall -Wextra -o $@ $< $(SIMAVR_CFLAGS) $(SIMAVR_LIBS)

flash: $(BUILD)/pad.hex
	avrdude -p $(MCU) -c arduino -P $(PORT) -b 115200 -U flash:w:$<:i

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)
