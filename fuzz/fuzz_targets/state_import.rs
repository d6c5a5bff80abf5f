//! State import (`PutState`, `cgpi import`): any bytes are refused with a
//! typed error or give an adapter whose own blob imports to the same state.
#![no_main]

use cgpi_core::Adapter;
use libfuzzer_sys::fuzz_target;

type A = Adapter<8, 8, 8, 32>;

fuzz_target!(|data: &[u8]| {
    if let Ok(a) = A::from_state(data) {
        let mut buf = vec![0u8; a.state_len()];
        let blob = a
            .export_state(&mut buf)
            .expect("export of an imported state");
        let b = A::from_state(blob).expect("re-import of an exported state");
        assert_eq!(a.digest(), b.digest());
    }
});
