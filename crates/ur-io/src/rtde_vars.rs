//! RTDE variable names and their types (the subset of URCL `src/rtde/data_package.cpp`
//! `g_type_list` that peghole, ur_rtde and `rtde.py` use; docs/protocols.md §1.5).

use crate::rtde::DataType;

/// Parses `<prefix><n>` with `n` in `range`, e.g. `output_int_register_24`.
fn register_index(name: &str, prefix: &str, range: std::ops::RangeInclusive<u32>) -> Option<u32> {
    let n: u32 = name.strip_prefix(prefix)?.parse().ok()?;
    range.contains(&n).then_some(n)
}

/// The type of an input variable (client → controller), or `None` if there is no such input.
pub fn input_type(name: &str) -> Option<DataType> {
    use DataType::*;
    if register_index(name, "input_int_register_", 0..=47).is_some() {
        return Some(Int32);
    }
    if register_index(name, "input_double_register_", 0..=47).is_some() {
        return Some(Double);
    }
    if register_index(name, "input_bit_register_", 64..=127).is_some() {
        return Some(Bool);
    }
    Some(match name {
        "input_bit_registers0_to_31" | "input_bit_registers32_to_63" => Uint32,
        "speed_slider_mask" => Uint32,
        "speed_slider_fraction" => Double,
        "standard_digital_output_mask"
        | "standard_digital_output"
        | "configurable_digital_output_mask"
        | "configurable_digital_output"
        | "tool_digital_output_mask"
        | "tool_digital_output"
        | "standard_analog_output_mask"
        | "standard_analog_output_type" => Uint8,
        "standard_analog_output_0" | "standard_analog_output_1" => Double,
        "external_force_torque" => Vector6d,
        _ => return None,
    })
}

/// The type of an output variable (controller → client), or `None` if the controller has no
/// such output. Input registers may also be read back as outputs.
pub fn output_type(name: &str) -> Option<DataType> {
    use DataType::*;
    if register_index(name, "output_int_register_", 0..=47).is_some() {
        return Some(Int32);
    }
    if register_index(name, "output_double_register_", 0..=47).is_some() {
        return Some(Double);
    }
    if register_index(name, "output_bit_register_", 64..=127).is_some() {
        return Some(Bool);
    }
    if name.starts_with("input_") {
        return input_type(name);
    }
    Some(match name {
        "timestamp"
        | "speed_scaling"
        | "target_speed_fraction"
        | "actual_execution_time"
        | "actual_momentum"
        | "actual_main_voltage"
        | "actual_robot_voltage"
        | "actual_robot_current"
        | "standard_analog_input0"
        | "standard_analog_input1"
        | "standard_analog_output0"
        | "standard_analog_output1"
        | "tool_analog_input0"
        | "tool_analog_input1"
        | "tool_output_voltage"
        | "tool_output_current"
        | "tool_temperature"
        | "io_current"
        | "payload" => Double,
        "actual_q"
        | "actual_qd"
        | "target_q"
        | "target_qd"
        | "target_qdd"
        | "target_current"
        | "target_moment"
        | "actual_current"
        | "actual_current_as_torque"
        | "joint_control_output"
        | "actual_TCP_pose"
        | "actual_TCP_speed"
        | "actual_TCP_force"
        | "target_TCP_pose"
        | "target_TCP_speed"
        | "joint_temperatures"
        | "actual_joint_voltage"
        | "tcp_offset"
        | "ft_raw_wrench"
        | "payload_inertia"
        | "tcp_force_scalar_vector" => Vector6d,
        "actual_tool_accelerometer" | "elbow_position" | "elbow_velocity" | "payload_cog" => {
            Vector3d
        }
        "robot_mode" | "safety_mode" | "safety_status" | "tool_mode" => Int32,
        "runtime_state"
        | "robot_status_bits"
        | "safety_status_bits"
        | "output_bit_registers0_to_31"
        | "output_bit_registers32_to_63"
        | "script_control_line"
        | "analog_io_types"
        | "tool_analog_input_types"
        | "euromap67_input_bits"
        | "euromap67_output_bits" => Uint32,
        "actual_digital_input_bits" | "actual_digital_output_bits" => Uint64,
        "joint_mode" => Vector6Int32,
        "tool_output_mode" | "tool_digital_output0_mode" | "tool_digital_output1_mode" => Uint8,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registers_parse_only_in_range() {
        assert_eq!(output_type("output_int_register_47"), Some(DataType::Int32));
        assert_eq!(output_type("output_int_register_48"), None);
        assert_eq!(input_type("input_bit_register_63"), None);
        assert_eq!(input_type("input_bit_register_64"), Some(DataType::Bool));
        assert_eq!(
            output_type("input_double_register_30"),
            Some(DataType::Double)
        );
        assert_eq!(
            input_type("actual_TCP_pose"),
            None,
            "outputs are not inputs"
        );
    }
}
