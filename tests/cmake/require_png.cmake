# ctest helper, included by the plot checks: require_png(PATH) fails unless PATH exists and starts
# with the PNG signature.
function(require_png path)
  if(NOT EXISTS "${path}")
    message(FATAL_ERROR "${path} was not written")
  endif()
  file(READ "${path}" _png LIMIT 8 HEX)
  if(NOT _png STREQUAL "89504e470d0a1a0a")
    message(FATAL_ERROR "${path} is not a PNG (starts ${_png})")
  endif()
endfunction()
