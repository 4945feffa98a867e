//! Hostile input, as an unauthenticated peer on the drone's network sends it: once a simulated
//! second, a malformed sample on every key of the drone's table (wrong type names, truncated and
//! random bytes under the right type name) and a malformed or bare request to every service it
//! answers. Malformed only: a well-formed command from a stranger is the access control's to
//! refuse, not the decoders'. The nodes must log, refuse, and go on flying.

use uav_protocol::keys::{Id, Kind, Scope, TABLE};
use uav_protocol::{Bus, Clock};

/// Requests time out after this long, ns of simulated time.
const QUERY_TIMEOUT: std::time::Duration = std::time::Duration::from_millis(200);

/// What was sent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sent {
    /// Malformed samples put.
    pub samples: u64,
    /// Malformed requests sent.
    pub requests: u64,
    /// Requests answered with an error, as a refusal should be.
    pub refused: u64,
}

/// The payloads of round `round`: empty, a CDR header with random bytes, and random bytes of a
/// length that varies (a deterministic generator: the runs repeat).
fn garbage(round: u64) -> [Vec<u8>; 3] {
    let mut state = round.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
    let mut bytes = |n: usize| {
        (0..n)
            .map(|_| {
                state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                (state >> 56) as u8
            })
            .collect::<Vec<u8>>()
    };
    let mut with_header = vec![0, 1, 0, 0];
    with_header.extend(bytes(12));
    let len = 1 + (round % 64) as usize;
    [Vec::new(), with_header, bytes(len)]
}

/// Sends hostile input to drone `id` from `from_s` of simulated time on, once a second, until
/// aborted; returns what it sent through `sent`.
pub async fn pester(
    bus: Bus,
    clock: Clock,
    id: Id,
    from_s: f64,
    sent: tokio::sync::watch::Sender<Sent>,
) -> anyhow::Result<()> {
    let rows: Vec<_> = TABLE.iter().filter(|s| s.scope == Scope::Drone).collect();
    let mut publishers = Vec::new();
    for spec in rows.iter().filter(|s| s.kind == Kind::Topic) {
        let key = spec.key_for(&id);
        let right = bus.raw_publisher(&key, spec.qos, spec.type_name).await?;
        let wrong = bus.raw_publisher(&key, spec.qos, "std_msgs/msg/String").await?;
        publishers.push((right, wrong));
    }
    let services: Vec<_> =
        rows.iter().filter(|s| s.kind == Kind::Service).map(|s| (s.key_for(&id), s.type_name)).collect();
    let mut at_ns = uav_protocol::clock::secs_to_ns(from_s);
    for round in 0u64.. {
        clock.sleep_until(at_ns).await;
        at_ns += uav_protocol::clock::NS_PER_S;
        let payloads = garbage(round);
        let mut count = Sent::default();
        for (right, wrong) in &publishers {
            for p in &payloads {
                right.put(p.clone()).await?;
                wrong.put(p.clone()).await?;
                count.samples += 2;
            }
        }
        for (key, type_name) in &services {
            for (t, p) in
                [("", Vec::new()), (*type_name, payloads[1].clone()), (*type_name, payloads[2].clone())]
            {
                count.requests += 1;
                if bus.raw_query(key, t, p, QUERY_TIMEOUT).await.is_err() {
                    count.refused += 1;
                }
            }
        }
        sent.send_modify(|s| {
            s.samples += count.samples;
            s.requests += count.requests;
            s.refused += count.refused;
        });
    }
    Ok(())
}
