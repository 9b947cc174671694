# FCD firmware, host tests and emulator. Outputs go to build/.
#   make test       build and run the host tests of the core
#   make emulator   build/fcd_emulator (the core + plant model on a pty)
#   make firmware   build/fcd.hex for the ATmega2560 (Debian gcc-avr, arduino-core-avr)
#   make flash PORT=/dev/ttyACM0

BUILD := build
CORE_SRC := src/fcd_protocol.cpp src/fcd_core.cpp
CORE_HDR := src/fcd_protocol.h src/fcd_core.h
EMU_HDR := emulator/plant.h emulator/rig.h

CXX ?= g++
HOST_FLAGS := -std=c++11 -O2 -Wall -Wextra -Werror
# The core must stay freestanding: build it as the AVR would (no exceptions, no RTTI).
CORE_FLAGS := $(HOST_FLAGS) -fno-exceptions -fno-rtti

.PHONY: all test emulator firmware flash clean
all: test emulator firmware

$(BUILD)/host/%.o: src/%.cpp $(CORE_HDR) | $(BUILD)/host
	$(CXX) $(CORE_FLAGS) -c $< -o $@

$(BUILD)/host/plant.o: emulator/plant.cpp emulator/plant.h | $(BUILD)/host
	$(CXX) $(HOST_FLAGS) -c $< -o $@

HOST_CORE := $(BUILD)/host/fcd_protocol.o $(BUILD)/host/fcd_core.o $(BUILD)/host/plant.o

$(BUILD)/test_core: test/test_core.cpp test/tiny_test.h $(EMU_HDR) $(HOST_CORE)
	$(CXX) $(HOST_FLAGS) $< $(HOST_CORE) -o $@

test: $(BUILD)/test_core
	./$(BUILD)/test_core

$(BUILD)/fcd_emulator: emulator/main.cpp $(EMU_HDR) $(HOST_CORE)
	$(CXX) $(HOST_FLAGS) $< $(HOST_CORE) -lutil -o $@

emulator: $(BUILD)/fcd_emulator

# --- AVR firmware, straight against the Arduino core (no arduino-mk) -----
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
ARDUINO_CORE := $(ARDUINO_DIR)/cores/arduino
MCU := atmega2560
AVR_DEFS := -mmcu=$(MCU) -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_MEGA2560 -DARDUINO_ARCH_AVR
AVR_INC := -I$(ARDUINO_CORE) -I$(ARDUINO_DIR)/variants/mega
AVR_COMMON := $(AVR_DEFS) $(AVR_INC) -Os -ffunction-sections -fdata-sections
AVR_CFLAGS := $(AVR_COMMON) -std=gnu11
AVR_CXXFLAGS := $(AVR_COMMON) -std=gnu++11 -fno-exceptions -fno-rtti -fno-threadsafe-statics
AVR_OBJ := $(BUILD)/avr

ARDUINO_C := $(wildcard $(ARDUINO_CORE)/*.c)
ARDUINO_CPP := $(wildcard $(ARDUINO_CORE)/*.cpp)
ARDUINO_S := $(wildcard $(ARDUINO_CORE)/*.S)
ARDUINO_OBJS := $(patsubst $(ARDUINO_CORE)/%,$(AVR_OBJ)/arduino/%.o,$(ARDUINO_C) $(ARDUINO_CPP) $(ARDUINO_S))
FW_OBJS := $(AVR_OBJ)/fcd.ino.o $(AVR_OBJ)/fcd_protocol.o $(AVR_OBJ)/fcd_core.o

$(AVR_OBJ)/arduino/%.c.o: $(ARDUINO_CORE)/%.c | $(AVR_OBJ)/arduino
	avr-gcc $(AVR_CFLAGS) -w -c $< -o $@
# gcc-avr 5.4's <float.h> defines DECIMAL_DIG for C99 only; WString.cpp needs it in C++.
$(AVR_OBJ)/arduino/%.cpp.o: $(ARDUINO_CORE)/%.cpp | $(AVR_OBJ)/arduino
	avr-g++ $(AVR_CXXFLAGS) -DDECIMAL_DIG=__DECIMAL_DIG__ -w -c $< -o $@
$(AVR_OBJ)/arduino/%.S.o: $(ARDUINO_CORE)/%.S | $(AVR_OBJ)/arduino
	avr-gcc $(AVR_DEFS) $(AVR_INC) -x assembler-with-cpp -c $< -o $@
$(AVR_OBJ)/libarduino.a: $(ARDUINO_OBJS)
	avr-gcc-ar rcs $@ $^

$(AVR_OBJ)/fcd.ino.o: fcd.ino $(CORE_HDR) | $(AVR_OBJ)
	avr-g++ $(AVR_CXXFLAGS) -Wall -Wextra -x c++ -c $< -o $@
$(AVR_OBJ)/%.o: src/%.cpp $(CORE_HDR) | $(AVR_OBJ)
	avr-g++ $(AVR_CXXFLAGS) -Wall -Wextra -Werror -c $< -o $@

$(BUILD)/fcd.elf: $(FW_OBJS) $(AVR_OBJ)/libarduino.a
	avr-gcc -mmcu=$(MCU) -Os -Wl,--gc-sections $(FW_OBJS) $(AVR_OBJ)/libarduino.a -lm -o $@

$(BUILD)/fcd.hex: $(BUILD)/fcd.elf
	avr-objcopy -O ihex -R .eeprom $< $@
	avr-size --mcu=$(MCU) -C $<

firmware: $(BUILD)/fcd.hex

PORT ?= /dev/ttyACM0
flash: $(BUILD)/fcd.hex
	avrdude -p $(MCU) -c wiring -P $(PORT) -b 115200 -D -U flash:w:$<:i

$(BUILD)/host $(AVR_OBJ) $(AVR_OBJ)/arduino:
	mkdir -p $@

clean:
	rm -rf $(BUILD)
