//! ROS 2 CDR `geometry_msgs/msg/WrenchStamped` as the log reader decodes it.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = peghole_log::decode_wrench_stamped(data);
});
