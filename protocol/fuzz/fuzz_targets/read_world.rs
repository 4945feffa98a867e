#![no_main]
//! Arbitrary text as a world file (a user's site): a world or a clear error, never a panic; a world
//! that loads finds its start (`World::start_xy`) and writes back to a file that loads the same.

use libfuzzer_sys::fuzz_target;
use uav_autonomy::world::World;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(world) = World::from_json(text, "fuzz.json") {
        let _ = world.start_xy();
        let again = serde_json::to_string(&world).expect("a world serializes");
        assert_eq!(World::from_json(&again, "again.json").expect("our own file loads"), world);
    }
});
