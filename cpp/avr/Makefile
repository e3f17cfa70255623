# Build the gait law for the atmega2560 with Debian's gcc-avr 5.4 + avr-libc and print its size.
#   make -C cpp/avr          (or: make -C cpp/avr check)   -> build/avr/gait_avr_check.elf + avr-size
# Needs: apt-get install gcc-avr avr-libc
AVR_CXX  ?= avr-g++
AVR_SIZE ?= avr-size
MCU      ?= atmega2560
F_CPU    ?= 16000000UL
STD      ?= gnu++11
BUILD    ?= ../../build/avr
CXXFLAGS  = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=$(STD) -Wall -Wextra -Werror -fno-exceptions \
            -fno-rtti -ffunction-sections -fdata-sections -I../include
LDFLAGS   = -mmcu=$(MCU) -Wl,--gc-sections -lm

.PHONY: all check cycles clean
all: check

check: $(BUILD)/gait_avr_check.elf $(BUILD)/policy_avr_check.elf
	$(AVR_SIZE) --format=avr --mcu=$(MCU) $(BUILD)/gait_avr_check.elf 2>/dev/null || $(AVR_SIZE) $(BUILD)/gait_avr_check.elf
	$(AVR_SIZE) --format=avr --mcu=$(MCU) $(BUILD)/policy_avr_check.elf 2>/dev/null || $(AVR_SIZE) $(BUILD)/policy_avr_check.elf

$(BUILD)/gait_avr_check.elf: gait_avr_check.cpp paper12_dirs.h ../include/echinus/gait.hpp ../include/echinus/defaults.hpp Makefile
	@mkdir -p $(BUILD)
	$(AVR_CXX) $(CXXFLAGS) gait_avr_check.cpp -o $@ $(LDFLAGS)

# the learned policy (policy.hpp) on top of the law: freestanding too (docs/learning.md)
$(BUILD)/policy_avr_check.elf: policy_avr_check.cpp paper12_dirs.h ../include/echinus/policy.hpp ../include/echinus/gait.hpp \
		../include/echinus/defaults.hpp Makefile
	@mkdir -p $(BUILD)
	$(AVR_CXX) $(CXXFLAGS) policy_avr_check.cpp -o $@ $(LDFLAGS)

# the policy's cycles in simavr (tests/test_policy_avr.py): PARAMS = the folder of a generated policy_avr_params.h;
# the firmware's -O2, as for the law's 13,132 cycles (docs/firmware.md)
PARAMS ?= $(BUILD)
cycles: $(BUILD)/policy_avr_cycles.elf
$(BUILD)/policy_avr_cycles.elf: policy_avr_cycles.cpp paper12_dirs.h $(PARAMS)/policy_avr_params.h ../include/echinus/policy.hpp \
		../include/echinus/gait.hpp ../include/echinus/defaults.hpp Makefile
	@mkdir -p $(BUILD)
	$(AVR_CXX) $(subst -Os,-O2,$(CXXFLAGS)) -I$(PARAMS) policy_avr_cycles.cpp -o $@ $(LDFLAGS)
	$(AVR_SIZE) $@

clean:
	rm -f $(BUILD)/gait_avr_check.elf $(BUILD)/policy_avr_check.elf $(BUILD)/policy_avr_cycles.elf
