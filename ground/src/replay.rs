//! `uav-ground replay`: a recording's samples republished on their own keys with their original
//! spacing (scaled by `speed`), each with its key's QoS and its type's encoding, so viewers, the
//! report and the drone's own nodes (following the replayed `sim/clock`) run against a past flight.

use std::collections::HashMap;
use std::io::Read;

use uav_protocol::Bus;
use uav_protocol::bus::RawPublisher;
use uav_protocol::keys::{self, Qos};

use crate::record::{RecordError, key_matches};

/// What a replay sent.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Replayed {
    /// Messages republished.
    pub messages: u64,
    /// Messages left out by the key filter.
    pub skipped: u64,
    /// Why reading stopped before the end, if it did (a damaged file).
    pub cut: Option<String>,
}

/// Republishes the messages of `input` on `bus` whose keys match one of `keys`, `speed` times
/// as fast as recorded, until the end or `stop`.
pub async fn replay<R: Read>(
    bus: &Bus,
    input: R,
    keys: &[String],
    speed: f64,
    stop: impl Future<Output = ()>,
) -> Result<Replayed, RecordError> {
    let mut publishers: HashMap<u16, RawPublisher> = HashMap::new();
    let mut done = Replayed::default();
    let (mut first_log_ns, start) = (None, tokio::time::Instant::now());
    tokio::pin!(stop);
    for message in mcap::io::MessageReader::new(input) {
        let m = match message {
            Ok(m) => m,
            Err(e) => {
                done.cut = Some(e.to_string());
                break;
            }
        };
        let topic = &m.channel.topic;
        if !keys.iter().any(|k| key_matches(k, topic)) {
            done.skipped += 1;
            continue;
        }
        if let std::collections::hash_map::Entry::Vacant(slot) = publishers.entry(m.channel.id) {
            let qos = keys::parse(topic).map_or(Qos::Reliable, |(_, spec)| spec.qos);
            let type_name = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            slot.insert(bus.raw_publisher(topic, qos, type_name).await?);
        }
        let t0 = *first_log_ns.get_or_insert(m.log_time);
        let due = start + uav_protocol::clock::duration_s(m.log_time.saturating_sub(t0) as f64 / 1e9 / speed);
        tokio::select! {
            () = &mut stop => break,
            () = tokio::time::sleep_until(due) => {}
        }
        if let Some(p) = publishers.get(&m.channel.id) {
            p.put(m.data.into_owned()).await?;
            done.messages += 1;
        }
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;
    use std::time::Duration;

    use uav_protocol::msg::{Header, MarkerDetectionArray, Pose, PoseStamped};
    use uav_protocol::{Envelope, Id};

    use super::*;
    use crate::record::Recorder;

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_recording_is_republished_in_order_on_its_keys() {
        // A reliable key (every sample is delivered), and a pose key the filter leaves out.
        let array = |i: u64| MarkerDetectionArray { header: Header::new(i, "cam"), detections: vec![] };
        let pose = |i: u64| PoseStamped { header: Header::new(i, "world"), pose: Pose::default() };
        let mut buf = Cursor::new(Vec::new());
        let mut r = Recorder::new(&mut buf).unwrap();
        for i in 0..10u64 {
            r.write(&Envelope::encode("uav/1/detections", &array(i)).unwrap(), i * 10_000_000).unwrap();
            r.write(&Envelope::encode("uav/1/pose", &pose(i)).unwrap(), i * 10_000_000).unwrap();
        }
        r.finish().unwrap();
        let bytes = buf.into_inner();
        let (a, b, _) = uav_protocol::testing::loopback_pair().await.unwrap();
        let id = Id::new("1").unwrap();
        let sub = b.subscriber(&keys::detections(&id)).await.unwrap();
        // Declarations travel asynchronously: probe (bounded) until the subscriber hears `a`.
        let mut probe = a.publisher(&keys::detections(&id)).await.unwrap();
        let mut heard = false;
        for _ in 0..200 {
            probe.put(&array(1_000)).await.unwrap();
            tokio::time::sleep(Duration::from_millis(10)).await;
            if sub.try_recv().unwrap().is_some() {
                heard = true;
                break;
            }
        }
        assert!(heard, "the subscriber never heard the replaying session");
        while sub.try_recv().unwrap().is_some() {}
        let done =
            replay(&a, bytes.as_slice(), &["uav/*/detections".to_string()], 20.0, std::future::pending())
                .await
                .unwrap();
        assert_eq!((done.messages, done.skipped, done.cut), (10, 10, None));
        let mut stamps = Vec::new();
        for _ in 0..200 {
            while let Some(m) = sub.try_recv().unwrap() {
                stamps.push(m.msg.header.stamp.as_ns());
            }
            if stamps.len() >= 10 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        stamps.retain(|&s| s < 1_000);
        assert_eq!(stamps, (0..10).collect::<Vec<_>>());
    }
}
