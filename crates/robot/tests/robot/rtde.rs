//! RTDE packages against golden bytes written by hand from UR's RTDE guide, and the parsers
//! under random bytes.

use egopat3d_robot::rtde::codec::{self, CodecError, Package, Side, Value, VarType};
use egopat3d_robot::rtde::vars::{input_type, output_type};
use proptest::prelude::*;

#[test]
fn client_packages_equal_the_guide() {
    // V: size 5, 'V', uint16 protocol version 2
    assert_eq!(
        Package::RequestProtocolVersion(2).encode(),
        [0x00, 0x05, 0x56, 0x00, 0x02]
    );
    // v: size 3, no payload
    assert_eq!(Package::GetUrcontrolVersion.encode(), [0x00, 0x03, 0x76]);
    // O: size 29, 'O', double 125.0 = 0x405F400000000000, "timestamp,actual_q"
    let mut want = vec![0x00, 0x1D, 0x4F, 0x40, 0x5F, 0x40, 0, 0, 0, 0, 0];
    want.extend(b"timestamp,actual_q");
    assert_eq!(
        Package::SetupOutputs {
            frequency: 125.0,
            names: vec!["timestamp".into(), "actual_q".into()]
        }
        .encode(),
        want
    );
    // I: size 3 + 21, 'I', "speed_slider_fraction"
    let mut want = vec![0x00, 0x18, 0x49];
    want.extend(b"speed_slider_fraction");
    assert_eq!(
        Package::SetupInputs(vec!["speed_slider_fraction".into()]).encode(),
        want
    );
    assert_eq!(Package::Start.encode(), [0x00, 0x03, 0x53]);
    assert_eq!(Package::Pause.encode(), [0x00, 0x03, 0x50]);
}

#[test]
fn controller_packages_decode_from_the_guide() {
    let dec = |b: &[u8]| codec::split(b, Side::Controller).unwrap().unwrap();
    assert_eq!(
        dec(&[0x00, 0x04, 0x56, 0x01]),
        (Package::ProtocolVersionReply(true), 4)
    );
    let v = [
        0x00, 0x13, 0x76, 0, 0, 0, 5, 0, 0, 0, 11, 0, 0, 0, 2, 0, 0, 0, 7,
    ];
    assert_eq!(dec(&v).0, Package::UrcontrolVersion([5, 11, 2, 7]));
    let mut o = vec![0x00, 0x13, 0x4F, 0x01];
    o.extend(b"DOUBLE,VECTOR6D");
    assert_eq!(
        dec(&o).0,
        Package::SetupReply {
            kind: b'O',
            recipe_id: 1,
            types: vec!["DOUBLE".into(), "VECTOR6D".into()]
        }
    );
    assert_eq!(
        dec(&[0x00, 0x04, 0x53, 0x01]).0,
        Package::Accepted {
            kind: b'S',
            ok: true
        }
    );
    // U: recipe 1, DOUBLE 1.5 = 0x3FF8000000000000, INT32 -1, UINT32 2
    let u = [
        0x00, 0x14, 0x55, 0x01, 0x3F, 0xF8, 0, 0, 0, 0, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0, 0, 0, 2,
    ];
    let Package::Data {
        recipe_id: 1,
        payload,
    } = dec(&u).0
    else {
        panic!("not data")
    };
    let values = codec::unpack(
        &[VarType::Double, VarType::Int32, VarType::Uint32],
        &payload,
    )
    .unwrap();
    assert_eq!(
        values,
        [Value::Double(1.5), Value::Int32(-1), Value::Uint32(2)]
    );
    assert_eq!(codec::pack(&values), &u[4..]);
    // M (v2): message length, message, source length, source, warning level
    let m = [0x00, 0x09, 0x4D, 0x02, b'h', b'i', 0x01, b'x', 0x03];
    assert_eq!(
        dec(&m).0,
        Package::Text {
            message: "hi".into(),
            source: "x".into(),
            level: 3
        }
    );
    assert_eq!(
        Package::Text {
            message: "hi".into(),
            source: "x".into(),
            level: 3
        }
        .encode(),
        m
    );
    // a partial package waits for more
    assert!(codec::split(&m[..5], Side::Controller).unwrap().is_none());
}

#[test]
fn bad_packages_are_errors() {
    assert!(matches!(
        codec::split(&[0x00, 0x02, 0x56], Side::Client),
        Err(CodecError::BadSize(2))
    ));
    assert!(matches!(
        codec::split(&[0x00, 0x03, b'Z'], Side::Client),
        Err(CodecError::UnknownType(b'Z'))
    ));
    assert!(matches!(
        codec::split(&[0x00, 0x04, 0x56, 0x02], Side::Client),
        Err(CodecError::BadPayload { .. })
    ));
    assert!(codec::unpack(&[VarType::Vector6d], &[0u8; 47]).is_err());
}

#[test]
fn the_documented_variables_have_their_types() {
    assert_eq!(output_type("actual_q"), Some(VarType::Vector6d));
    assert_eq!(output_type("actual_TCP_pose"), Some(VarType::Vector6d));
    assert_eq!(output_type("robot_mode"), Some(VarType::Int32));
    assert_eq!(output_type("runtime_state"), Some(VarType::Uint32));
    assert_eq!(
        output_type("actual_digital_input_bits"),
        Some(VarType::Uint64)
    );
    assert_eq!(output_type("joint_mode"), Some(VarType::Vector6Int32));
    assert_eq!(output_type("output_int_register_47"), Some(VarType::Int32));
    assert_eq!(
        output_type("output_double_register_0"),
        Some(VarType::Double)
    );
    assert_eq!(output_type("output_bit_register_64"), Some(VarType::Bool));
    assert_eq!(output_type("output_int_register_48"), None);
    assert_eq!(output_type("output_int_register_01"), None);
    assert_eq!(output_type("actual_tcp_pose"), None);
    assert_eq!(input_type("speed_slider_fraction"), Some(VarType::Double));
    assert_eq!(input_type("actual_q"), None);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn rtde_parsers_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300), controller in any::<bool>()) {
        let from = if controller { Side::Controller } else { Side::Client };
        let _ = codec::split(&bytes, from);
        let _ = codec::read(&mut bytes.as_slice(), from);
        if let Some(&k) = bytes.first() {
            let _ = Package::decode(k, &bytes[1..], from);
        }
        let types = [VarType::Double, VarType::Vector6d, VarType::Int32, VarType::Bool];
        let _ = codec::unpack(&types, &bytes);
    }

    #[test]
    fn well_formed_packages_round_trip(names in proptest::collection::vec("[a-z_]{1,12}", 1..6), f in 1.0f64..500.0) {
        let p = Package::SetupOutputs { frequency: f, names };
        let (back, n) = codec::split(&p.encode(), Side::Client).unwrap().unwrap();
        prop_assert_eq!(n, p.encode().len());
        prop_assert_eq!(back, p);
    }
}
