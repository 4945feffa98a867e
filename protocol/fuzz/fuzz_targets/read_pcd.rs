#![no_main]
//! Arbitrary bytes as a PCD scan: a scan or an error, never a panic; a scan written in binary
//! reads back to the same points.

use libfuzzer_sys::fuzz_target;
use uav_autonomy::map::pcd;

fuzz_target!(|data: &[u8]| {
    if let Ok(scan) = pcd::read(&mut &data[..]) {
        let mut out = Vec::new();
        pcd::write(&scan, &mut out).expect("writing to memory");
        let again = pcd::read(&mut out.as_slice()).expect("our own file reads back");
        assert_eq!(again.points, scan.points);
    }
});
