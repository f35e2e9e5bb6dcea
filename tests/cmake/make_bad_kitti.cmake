# ctest helper: lay out small KITTI folders that are wrong in one way each.
file(REMOVE_RECURSE "${DIR}")
file(MAKE_DIRECTORY "${DIR}/truncated/velodyne" "${DIR}/mismatch/velodyne" "${DIR}/no_poses/velodyne")
string(REPEAT "0123456789abcdef" 64 scan)  # 64 points of 16 bytes
file(WRITE "${DIR}/truncated/velodyne/000000.bin" "${scan}")
file(WRITE "${DIR}/truncated/velodyne/000001.bin" "0123456789")  # 10 bytes: truncated
file(WRITE "${DIR}/mismatch/velodyne/000000.bin" "${scan}")
file(WRITE "${DIR}/mismatch/velodyne/000001.bin" "${scan}")
file(WRITE "${DIR}/mismatch/poses.txt" "1 0 0 0 0 1 0 0 0 0 1 0\n")
file(WRITE "${DIR}/no_poses/velodyne/000000.bin" "${scan}")  # good scans, no poses.txt
file(WRITE "${DIR}/no_poses/velodyne/000001.bin" "${scan}")
file(MAKE_DIRECTORY "${DIR}/stuck_times/velodyne")  # good scans, times that do not increase
file(WRITE "${DIR}/stuck_times/velodyne/000000.bin" "${scan}")
file(WRITE "${DIR}/stuck_times/velodyne/000001.bin" "${scan}")
file(WRITE "${DIR}/stuck_times/times.txt" "0.5\n0.5\n")
file(MAKE_DIRECTORY "${DIR}/bad_times/velodyne")  # good scans, a time that is not a number
file(WRITE "${DIR}/bad_times/velodyne/000000.bin" "${scan}")
file(WRITE "${DIR}/bad_times/velodyne/000001.bin" "${scan}")
file(WRITE "${DIR}/bad_times/times.txt" "0.0\n0.1 s\n")
