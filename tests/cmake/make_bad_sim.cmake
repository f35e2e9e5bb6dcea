# ctest helper: from the sequence vmpp_sim wrote in SRC, make copies that are wrong in one way each.
foreach(_d bad_imu truncated times imu_backwards bad_calibration bad_ground_truth times_order times_line imu_repeated
           imu_short ground_truth_short)
  file(REMOVE_RECURSE "${DST}/${_d}")
  file(COPY "${SRC}/" DESTINATION "${DST}/${_d}")
endforeach()
# DST/<dir>/<file>: SRC's <file> with every match of <regex> replaced.
function(bad_copy dir file regex replacement)
  file(READ "${SRC}/${file}" _text)
  string(REGEX REPLACE "${regex}" "${replacement}" _text "${_text}")
  file(WRITE "${DST}/${dir}/${file}" "${_text}")
endfunction()
bad_copy(bad_imu imu.csv "\n([^\n]*)\n" "\n\\1\n0.01,nonsense\n")
bad_copy(imu_backwards imu.csv "\n([^\n]*)\n" "\n\\1\n-1,0,0,0,0,0,9.81\n")
file(WRITE "${DST}/truncated/velodyne/000003.bin" "0123456789")
bad_copy(times times.txt "[^\n]*\n$" "")
bad_copy(times_order times.txt "^[^\n]*\n" "5 5.1\n")
file(WRITE "${DST}/bad_calibration/calibration.txt" "1 0 0 0\n0 2 0 0\n0 0 1 0\n")
bad_copy(bad_ground_truth ground_truth.tum "^([^\n]*)\n" "\\1\nnonsense\n")
bad_copy(times_line times.txt "^[^\n]*\n" "0 zero\n")
bad_copy(imu_repeated imu.csv "\n([^\n]*)\n" "\n\\1\n\\1\n")
# Only the first lines of the file: the IMU ends, or the ground truth, before the scans do.
bad_copy(imu_short imu.csv "^([^\n]*\n[^\n]*\n[^\n]*\n).*$" "\\1")
bad_copy(ground_truth_short ground_truth.tum "^([^\n]*\n).*$" "\\1")
