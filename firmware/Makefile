# echinus firmware for the Arduino Mega 2560 (atmega2560 @ 16 MHz), plain avr-gcc + avr-libc.
#
#   make -C firmware          ELF + HEX in firmware/build/, prints flash and RAM use
#   make -C firmware sil      the software-in-the-loop harness firmware/build/libechinus_sil.so (libsimavr)
#   make -C firmware flash PORT=/dev/ttyACM0   upload with avrdude (stk500v2, the Mega's bootloader)
#   make -C firmware LAW=float BUILD=build/float   the same with the gait law in float (for comparison)
#   make -C firmware GAIT=../out/tune/gait.toml   the gait law's reset defaults from that [gait] table
#                     (`echinus tune`'s output; tools/gen_defaults.py --gait writes $(BUILD)/gen first)
#   make -C firmware clean
#
# Needs: apt-get install gcc-avr avr-libc            (firmware)
#        apt-get install simavr libsimavr-dev libelf-dev   (sil)
AVR_CXX     ?= avr-g++
AVR_OBJCOPY ?= avr-objcopy
AVR_SIZE    ?= avr-size
CC          ?= cc
PKG_CONFIG  ?= pkg-config
MCU         ?= atmega2560
F_CPU       ?= 16000000UL
BUILD       ?= build
PORT        ?= /dev/ttyACM0
LAW         ?= fixed
GAIT        ?=
PYTHON      ?= python3

SRC   := src/main.cpp src/hw.cpp src/wit.cpp src/link.cpp
HDR   := $(wildcard src/*.h) ../cpp/include/echinus/gait.hpp ../cpp/include/echinus/defaults.hpp
ELF   := $(BUILD)/echinus.elf
HEX   := $(BUILD)/echinus.hex
SIL   := $(BUILD)/libechinus_sil.so
# GAIT=FILE: a generated defaults.hpp under $(BUILD)/gen, found before ../cpp/include's.
GEN_HDR := $(if $(GAIT),$(BUILD)/gen/cpp/include/echinus/defaults.hpp)

CXXFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -O2 -std=gnu++11 -Wall -Wextra -Werror -fno-exceptions -fno-rtti \
            -fno-threadsafe-statics -ffunction-sections -fdata-sections -Isrc $(if $(GAIT),-I$(BUILD)/gen/cpp/include) -I../cpp/include \
            $(if $(filter float,$(LAW)),-DECHINUS_LAW_FLOAT)
LDFLAGS  := -mmcu=$(MCU) -Wl,--gc-sections -lm

.PHONY: all firmware sil size flash clean
all: firmware

firmware: $(HEX)
	@$(MAKE) --no-print-directory size

$(ELF): $(SRC) $(HDR) $(GEN_HDR) Makefile
	@mkdir -p $(BUILD)
	$(AVR_CXX) $(CXXFLAGS) $(SRC) -o $@ $(LDFLAGS)

$(BUILD)/gen/cpp/include/echinus/defaults.hpp: $(GAIT) ../tools/gen_defaults.py ../src/echinus/data/defaults.toml
	PYTHONPATH=../src $(PYTHON) ../tools/gen_defaults.py --gait $(GAIT) --out $(BUILD)/gen

$(HEX): $(ELF)
	$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

# Flash = .text + .data (the initial values live in flash); RAM = .data + .bss (+ .noinit).
size: $(ELF)
	@$(AVR_SIZE) -A $(ELF) | awk -v elf=$(ELF) ' \
	  $$1==".text"{t=$$2} $$1==".data"{d=$$2} $$1==".bss"{b=$$2} $$1==".noinit"{n=$$2} \
	  END{printf "%s: flash %d of 262144 bytes (%.1f%%), RAM %d of 8192 bytes (%.1f%%) static\n", \
	      elf, t+d, 100*(t+d)/262144, d+b+n, 100*(d+b+n)/8192}'

sil: $(SIL)

$(SIL): sil/harness.c src/pins.h Makefile
	@mkdir -p $(BUILD)
	@$(PKG_CONFIG) --exists simavr || { echo "libsimavr not found: apt-get install simavr libsimavr-dev libelf-dev"; exit 1; }
	$(CC) -O2 -std=gnu11 -Wall -Wextra -fPIC -shared -Isrc $$($(PKG_CONFIG) --cflags simavr) sil/harness.c \
	  -o $@ $$($(PKG_CONFIG) --libs simavr) -lelf

flash: $(HEX)
	avrdude -p $(MCU) -c wiring -P $(PORT) -b 115200 -D -U flash:w:$(HEX):i

clean:
	rm -rf $(BUILD)
