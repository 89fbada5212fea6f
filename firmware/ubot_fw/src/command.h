/* command.h - execution of intact requests. A handler only acts and returns a
 * status; protocol.cpp hands that status to report.cpp, which sends the one
 * reply (grbl's report_status_message(gc_execute_line(line))). */
#ifndef UBOT_COMMAND_H
#define UBOT_COMMAND_H
#include <stdint.h>

/* Execute one intact request (type, payload of n bytes). Returns UBOT_ERR_NONE
 * when it was accepted and done, else the ubot_error code of the refusal
 * (UNKNOWN_MSG, BAD_LENGTH, RANGE, EEPROM); a refused request changes nothing,
 * except that EEPROM means the new settings are in effect but not stored. */
uint8_t command_execute(uint8_t type, const uint8_t *payload, uint8_t n);

#endif
