# Runs BINARY --help and fails unless every flag in FLAGS (comma-separated names) is listed with
# a description, "--name (meaning)", as absl prints it. absl's default filter lists only flags
# defined in a file named after the binary, so a tool whose flags live in main.cc printed
# "No flags matched": this catches that and a flag that loses its description.
execute_process(COMMAND ${BINARY} --help OUTPUT_VARIABLE out ERROR_VARIABLE err RESULT_VARIABLE rc)
string(APPEND out "${err}")
string(REPLACE "," ";" flags "${FLAGS}")
foreach(flag IN LISTS flags)
  string(FIND "${out}" "--${flag} (" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "${BINARY} --help does not describe --${flag}; it printed:\n${out}")
  endif()
endforeach()
if(out MATCHES "No flags matched")
  message(FATAL_ERROR "${BINARY} --help printed 'No flags matched':\n${out}")
endif()
