//! ROS 2 on zenoh as rmw_zenoh speaks it (its `docs/design.md`): a topic's data on the key
//! expression `<domain>/<fully qualified name without the leading />/<DDS type>/<RIHS01
//! hash>`, each publication with an attachment (sequence number, source timestamp, the
//! publisher's gid), and liveliness tokens `@ros2_lv/<domain>/<session id>/<node id>/<entity
//! id>/<NN|MP>/<enclave>/<namespace>/<node>[/<topic>/<type>/<hash>/<qos>]` (`/` inside a name
//! written `%`) that announce the node and its publishers to the ROS 2 graph.

pub mod messages;
pub mod typehash;

use typehash::TypeDescription;
use zenoh_ext::ZSerializer;

/// The admin space of rmw_zenoh's liveliness tokens.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// The QoS a publisher of the bridge announces, in rmw_zenoh's token form
/// `reliability:durability:history,depth:deadline:lifespan:liveliness` with rmw_zenoh's
/// defaults left empty: reliable (default), volatile (2), keep last (default) of 10 samples,
/// no deadline, lifespan or liveliness lease.
pub const PUBLISHER_QOS: &str = ":2:,10:,:,:,,";

/// A name with every `/` written `%` (liveliness token chunks cannot hold `/`).
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The data key expression of a topic: `<domain>/<name without leading />/<type>/<hash>`.
pub fn topic_key(domain_id: u32, fully_qualified: &str, t: &TypeDescription) -> String {
    format!(
        "{domain_id}/{}/{}/{}",
        fully_qualified.trim_matches('/'),
        typehash::dds_type_name(t),
        typehash::rihs01(t)
    )
}

/// Who the bridge is in the ROS 2 graph.
#[derive(Debug, Clone)]
pub struct NodeIdentity {
    /// ROS 2 domain id.
    pub domain_id: u32,
    /// The zenoh session id as text.
    pub zid: String,
    /// The node's id within the session.
    pub node_id: u32,
    /// The namespace, `""` or `/…`.
    pub namespace: String,
    /// The node name.
    pub name: String,
}

impl NodeIdentity {
    fn prefix(&self, entity_id: u32, kind: &str) -> String {
        let ns = if self.namespace.is_empty() {
            "/"
        } else {
            &self.namespace
        };
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{entity_id}/{kind}/%/{}/{}",
            self.domain_id,
            self.zid,
            self.node_id,
            mangle(ns),
            mangle(&self.name)
        )
    }

    /// The node's liveliness token.
    pub fn node_token(&self) -> String {
        self.prefix(self.node_id, "NN")
    }

    /// A publisher's liveliness token.
    pub fn publisher_token(
        &self,
        entity_id: u32,
        fully_qualified: &str,
        t: &TypeDescription,
    ) -> String {
        format!(
            "{}/{}/{}/{}/{PUBLISHER_QOS}",
            self.prefix(entity_id, "MP"),
            mangle(fully_qualified),
            typehash::dds_type_name(t),
            typehash::rihs01(t)
        )
    }
}

/// A publisher's gid as rmw_zenoh derives it: the XXH3 128-bit hash of its liveliness token,
/// low 64 bits then high 64 bits, little-endian.
pub fn gid(token: &str) -> [u8; 16] {
    let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
    let mut out = [0u8; 16];
    out[..8].copy_from_slice(&(h as u64).to_le_bytes());
    out[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    out
}

/// The attachment of one publication, serialized with zenoh's own serializer as rmw_zenoh
/// reads it: `int64` sequence number, `int64` source timestamp (ns since the Unix epoch),
/// and the 16-byte gid as a sequence (a LEB128 length, then the bytes).
pub fn attachment(
    sequence_number: i64,
    source_timestamp_ns: i64,
    gid: &[u8; 16],
) -> zenoh::bytes::ZBytes {
    let mut s = ZSerializer::new();
    s.serialize(sequence_number);
    s.serialize(source_timestamp_ns);
    s.serialize(*gid);
    s.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_tokens_follow_rmw_zenoh() {
        assert_eq!(
            topic_key(0, "/imu/data", &typehash::IMU),
            "0/imu/data/sensor_msgs::msg::dds_::Imu_/RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b"
        );
        let node = NodeIdentity {
            domain_id: 3,
            zid: "a1b2".to_owned(),
            node_id: 0,
            namespace: String::new(),
            name: "mti_bridge".to_owned(),
        };
        assert_eq!(node.node_token(), "@ros2_lv/3/a1b2/0/0/NN/%/%/mti_bridge");
        let t = node.publisher_token(2, "/imu/data", &typehash::TEMPERATURE);
        assert_eq!(
            t,
            format!(
                "@ros2_lv/3/a1b2/0/2/MP/%/%/mti_bridge/%imu%data/sensor_msgs::msg::dds_::Temperature_/{}/:2:,10:,:,:,,",
                typehash::rihs01(&typehash::TEMPERATURE)
            )
        );
        let ns = NodeIdentity {
            namespace: "/robot1".to_owned(),
            ..node
        };
        assert_eq!(
            ns.node_token(),
            "@ros2_lv/3/a1b2/0/0/NN/%/%robot1/mti_bridge"
        );
    }

    #[test]
    fn the_attachment_is_33_bytes_in_rmw_zenoh_order() {
        let g: [u8; 16] = std::array::from_fn(|i| i as u8 + 1);
        let a = attachment(7, 1_700_000_000_123_456_789, &g)
            .to_bytes()
            .into_owned();
        assert_eq!(a.len(), 33);
        assert_eq!(a[..8], 7i64.to_le_bytes());
        assert_eq!(a[8..16], 1_700_000_000_123_456_789i64.to_le_bytes());
        assert_eq!(a[16], 16);
        assert_eq!(a[17..], g);
        // gid: distinct tokens, distinct gids, stable for one token
        assert_ne!(gid("a"), gid("b"));
        assert_eq!(gid("a"), gid("a"));
    }
}
