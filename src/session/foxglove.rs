//! What an engineer opens a recording with (issue 24): the scope, its tube, the contact's force
//! and the lumen wall as Foxglove's well-known schemas, beside endobridge's own channels. The
//! messages are the official SDK's types (`foxglove` crate, protobuf, its own schema
//! descriptors), so Foxglove's 3D panel draws them as they are.
//!
//! Frames: `world` (the scene's, as baked) and `tip` (the scope's tip: x right, y down, z
//! forward, as `ScopePose::world_from_tip` says); the transform on `/scope/world_from_tip`
//! places `tip` in `world`. Units: Foxglove's metres (the project's millimetres × 0.001), its
//! nanoseconds of the recording's host clock.

use crate::contact::Contact;
use crate::scope::TubeCurve;
use foxglove::Encode;
use foxglove::schemas::{
    ArrowPrimitive, Color, CompressedImage, FrameTransform, LinePrimitive, Point3, Pose,
    Quaternion, SceneEntity, SceneUpdate, Timestamp, TriangleListPrimitive, Vector3,
};
use glam::{DAffine3, DQuat, DVec3};

/// The world's frame.
pub const WORLD: &str = "world";
/// The tip's frame.
pub const TIP: &str = "tip";
/// The bending section's base: where the bend starts (x, y, z as the tip's at no bend).
pub const BASE: &str = "base";
/// mm → m.
const M: f64 = 1e-3;
/// The force arrow's length per newton, m (10 mm a newton: the comfort limit's 3 N is 30 mm).
pub const ARROW_M_PER_N: f64 = 0.010;

/// The Foxglove channels a recording may hold, by index into [`TOPICS`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Topic {
    /// foxglove.FrameTransform: `tip` in `world`.
    Tip = 0,
    /// foxglove.SceneUpdate: the tube's curve as a line of its diameter.
    Tube = 1,
    /// foxglove.SceneUpdate: the contact's force as an arrow from the tip along the push.
    Force = 2,
    /// foxglove.SceneUpdate: the lumen wall, once, decimated.
    Wall = 3,
    /// foxglove.CompressedImage (JPEG): the scope camera.
    Camera = 4,
    /// endobridge.ScopeState (JSON): what the plots show, in the project's units (mm,
    /// degrees, N), with the force's comfort and maximum on every message.
    State = 5,
    /// foxglove.FrameTransform: `base` (the bending section's base) in `world`.
    Base = 6,
}

impl Topic {
    /// Every topic, in the order of [`TOPICS`].
    pub const ALL: [Topic; 7] = [
        Topic::Tip,
        Topic::Tube,
        Topic::Force,
        Topic::Wall,
        Topic::Camera,
        Topic::State,
        Topic::Base,
    ];

    /// Its message encoding: Foxglove's schemas are protobuf, the state JSON.
    pub fn encoding(self) -> &'static str {
        match self {
            Topic::State => "json",
            _ => "protobuf",
        }
    }
}

/// Each topic's name and schema name, in [`Topic`]'s order.
pub const TOPICS: [(&str, &str); 7] = [
    ("/scope/world_from_tip", "foxglove.FrameTransform"),
    ("/scope/tube", "foxglove.SceneUpdate"),
    ("/contact/force", "foxglove.SceneUpdate"),
    ("/scene/wall", "foxglove.SceneUpdate"),
    ("/scope/camera", "foxglove.CompressedImage"),
    ("/scope/state", "endobridge.ScopeState"),
    ("/scope/world_from_base", "foxglove.FrameTransform"),
];

/// `/scope/state`'s JSON schema.
const STATE_SCHEMA: &str = r#"{"type":"object","properties":{"insertion_mm":{"type":"number"},"roll_deg":{"type":"number"},"knob_ud_deg":{"type":"number"},"knob_lr_deg":{"type":"number"},"bend_deg":{"type":"number"},"in_contact":{"type":"boolean"},"depth_mm":{"type":"number"},"force_n":{"type":"number"},"comfort_n":{"type":"number"},"max_force_n":{"type":"number"},"buttons":{"type":"integer"}}}"#;

/// The force's lines on the plots: the comfort limit (the scene's `[assessment] comfort_n`)
/// and the most the rig is commanded (`[force] max_force_n`), N.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub comfort_n: f64,
    pub max_force_n: f64,
}

impl Limits {
    /// From the assessment's thresholds (the scene file's, as the report takes them) and the
    /// force law's parameters.
    pub fn of(assessment: &crate::assess::Params, force: &crate::contact::ForceParams) -> Self {
        Self {
            comfort_n: assessment.comfort_n,
            max_force_n: force.max_force_n,
        }
    }
}

/// The topic's schema (name, encoding, descriptor set), from the SDK.
pub fn schema(t: Topic) -> foxglove::Schema {
    match t {
        Topic::Tip | Topic::Base => FrameTransform::get_schema(),
        Topic::Tube | Topic::Force | Topic::Wall => SceneUpdate::get_schema(),
        Topic::Camera => CompressedImage::get_schema(),
        Topic::State => Some(foxglove::Schema::new(
            TOPICS[Topic::State as usize].1,
            "jsonschema",
            STATE_SCHEMA.as_bytes().to_vec(),
        )),
    }
    .expect("the SDK's well-known schemas have a schema")
}

/// A message's bytes.
pub fn encode(m: &impl Encode) -> Vec<u8> {
    let mut buf = Vec::with_capacity(m.encoded_len().unwrap_or(256));
    // a Vec grows: encoding into it cannot run out of room
    let _ = m.encode(&mut buf);
    buf
}

/// A message on `topic` as the recorder's event, logged at `host_us`.
pub fn event(host_us: u64, topic: Topic, m: &impl Encode) -> crate::session::Event {
    crate::session::Event::Foxglove {
        host_us,
        topic,
        data: encode(m).into(),
    }
}

fn stamp(host_us: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (host_us / 1_000_000).min(u32::MAX as u64) as u32,
        (host_us % 1_000_000) as u32 * 1000,
    ))
}

fn point(p: DVec3) -> Point3 {
    Point3 {
        x: p.x * M,
        y: p.y * M,
        z: p.z * M,
    }
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn pose(at: DVec3, q: DQuat) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 {
            x: at.x * M,
            y: at.y * M,
            z: at.z * M,
        }),
        orientation: Some(Quaternion {
            x: q.x,
            y: q.y,
            z: q.z,
            w: q.w,
        }),
    })
}

fn entity(host_us: u64, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: stamp(host_us),
        frame_id: WORLD.into(),
        id: id.into(),
        ..Default::default()
    }
}

/// The tip in the world, on the sample's host time.
pub fn tip(host_us: u64, world_from_tip: &DAffine3) -> FrameTransform {
    transform(host_us, TIP, world_from_tip)
}

/// The frame `child` in the world, on the sample's host time.
pub fn transform(host_us: u64, child: &str, world_from: &DAffine3) -> FrameTransform {
    let (_, q, t) = world_from.to_scale_rotation_translation();
    let p = pose(t, q.normalize()).unwrap_or_default();
    FrameTransform {
        timestamp: stamp(host_us),
        parent_frame_id: WORLD.into(),
        child_frame_id: child.into(),
        translation: p.position,
        rotation: p.orientation,
    }
}

/// The tube's curve (§4.7: the inserted tube behind the bending head) as a black line of
/// its diameter, and the bending head, the last part, grey.
pub fn tube(host_us: u64, curve: &TubeCurve) -> SceneUpdate {
    let line = |points: &[DVec3], c: Option<Color>| LinePrimitive {
        r#type: foxglove::schemas::line_primitive::Type::LineStrip as i32,
        pose: pose(DVec3::ZERO, DQuat::IDENTITY),
        thickness: 2.0 * curve.radius_mm * M,
        scale_invariant: false,
        points: points.iter().map(|p| point(*p)).collect(),
        color: c,
        ..Default::default()
    };
    let n = curve.points.len();
    let tail = curve.tail_points.min(n);
    let mut e = entity(host_us, "tube");
    // the shaft, then the head (sharing the point where they meet)
    if tail >= 2 {
        e.lines
            .push(line(&curve.points[..tail], colour(0.05, 0.05, 0.05, 1.0)));
    }
    if n >= 2 {
        e.lines.push(line(
            &curve.points[tail.saturating_sub(1).min(n - 2)..],
            colour(0.45, 0.45, 0.5, 1.0),
        ));
    }
    SceneUpdate {
        entities: vec![e],
        ..Default::default()
    }
}

/// The contact's force as an arrow from the tip along the push on the scope (the wall's
/// normal), [`ARROW_M_PER_N`] long per newton, red; out of contact the arrow is deleted.
pub fn force(
    host_us: u64,
    world_from_tip: &DAffine3,
    contact: &Contact,
    force_n: f64,
) -> SceneUpdate {
    use foxglove::schemas::{SceneEntityDeletion, scene_entity_deletion};
    let n = contact.normal_world;
    if !(contact.in_contact && force_n.is_finite() && force_n > 0.0 && n.length_squared() > 0.0) {
        return SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: stamp(host_us),
                r#type: scene_entity_deletion::Type::MatchingId as i32,
                id: "force".into(),
            }],
            ..Default::default()
        };
    }
    // an arrow points along +x
    let q = DQuat::from_rotation_arc(DVec3::X, n.normalize());
    let length = force_n * ARROW_M_PER_N;
    let mut e = entity(host_us, "force");
    e.arrows.push(ArrowPrimitive {
        pose: pose(world_from_tip.translation, q),
        shaft_length: length * 0.8,
        shaft_diameter: 0.0015,
        head_length: length * 0.2,
        head_diameter: 0.004,
        color: colour(0.9, 0.1, 0.1, 1.0),
    });
    e.metadata.push(foxglove::schemas::KeyValuePair {
        key: "force_n".into(),
        value: format!("{force_n:.3}"),
    });
    SceneUpdate {
        entities: vec![e],
        ..Default::default()
    }
}

/// The lumen wall, once: its triangles (world, mm) decimated to at most `max_triangles` by
/// meshoptimizer's simplifier, as one translucent pink triangle list.
pub fn wall(
    host_us: u64,
    positions: &[[f32; 3]],
    indices: &[u32],
    max_triangles: usize,
) -> SceneUpdate {
    let target = (max_triangles * 3).min(indices.len()) / 3 * 3;
    let kept: Vec<u32> = if indices.len() > target && target > 0 {
        let adapter = meshopt::VertexDataAdapter::new(bytemuck::cast_slice(positions), 12, 0).ok();
        match adapter {
            Some(a) => meshopt::simplify(
                indices,
                &a,
                target,
                f32::MAX,
                meshopt::SimplifyOptions::None,
                None,
            ),
            None => indices.to_vec(),
        }
    } else {
        indices.to_vec()
    };
    // only the vertices the kept triangles use, renumbered
    let mut remap = vec![u32::MAX; positions.len()];
    let mut points = Vec::new();
    let mut out = Vec::with_capacity(kept.len());
    for &i in &kept {
        let r = &mut remap[i as usize];
        if *r == u32::MAX {
            *r = points.len() as u32;
            let p = positions[i as usize];
            points.push(point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)));
        }
        out.push(*r);
    }
    let mut e = entity(host_us, "wall");
    e.triangles.push(TriangleListPrimitive {
        pose: pose(DVec3::ZERO, DQuat::IDENTITY),
        points,
        color: colour(0.85, 0.45, 0.4, 0.35),
        indices: out,
        ..Default::default()
    });
    SceneUpdate {
        entities: vec![e],
        ..Default::default()
    }
}

/// The scope's state for the plots (`/scope/state`): the insertion and the bend used, the
/// roll and the knobs as calibrated, the contact and its force, and the force's limits.
pub fn state(p: &crate::pose::FramePose, limits: &Limits) -> Vec<u8> {
    let deg = f64::to_degrees;
    format!(
        r#"{{"insertion_mm":{:.3},"roll_deg":{:.3},"knob_ud_deg":{:.3},"knob_lr_deg":{:.3},"bend_deg":{:.3},"in_contact":{},"depth_mm":{:.3},"force_n":{:.4},"comfort_n":{},"max_force_n":{},"buttons":{}}}"#,
        p.pose.insertion_mm,
        deg(p.input.roll_rad),
        deg(p.input.bend_ud_rad),
        deg(p.input.bend_lr_rad),
        deg(p.pose.bend_rad),
        p.contact.in_contact,
        p.contact.depth_mm,
        if p.force_n.is_finite() { p.force_n } else { 0.0 },
        limits.comfort_n,
        limits.max_force_n,
        p.input.buttons
    )
    .into_bytes()
}

/// One sample's scope for Foxglove as the recorder's events: the tip, the tube along
/// `curve`, the force, the state and the bending section's base, each timed and logged at
/// `host_us`.
pub fn scope(
    host_us: u64,
    p: &crate::pose::FramePose,
    curve: &TubeCurve,
    limits: &Limits,
) -> [crate::session::Event; 5] {
    let at = &p.pose.world_from_tip;
    [
        event(host_us, Topic::Tip, &tip(host_us, at)),
        event(host_us, Topic::Tube, &tube(host_us, curve)),
        event(
            host_us,
            Topic::Force,
            &force(host_us, at, &p.contact, p.force_n),
        ),
        crate::session::Event::Foxglove {
            host_us,
            topic: Topic::State,
            data: state(p, limits).into(),
        },
        event(
            host_us,
            Topic::Base,
            &transform(host_us, BASE, &p.pose.world_from_base),
        ),
    ]
}

/// The lumen wall's positions and triangles copied out of a baked scene, to be decimated
/// elsewhere ([`WallSource::decimated`]).
pub struct WallSource {
    positions: Vec<[f32; 3]>,
    triangles: Vec<[u32; 3]>,
    lesions: Vec<crate::scene::lesions::Placed>,
}

impl WallSource {
    pub fn of(scene: &crate::scene::BakedScene) -> Self {
        Self {
            positions: scene.vertices.iter().map(|v| v.position).collect(),
            triangles: scene.triangles.clone(),
            lesions: scene.meta.lesions.clone(),
        }
    }

    /// The wall ([`wall`]), its vertices welded where the lapped patches split them (the same
    /// position), so that the simplifier sees one surface, and the case's lesions
    /// ([`lesions`]); None for `max_triangles` 0 (`[service] foxglove_wall_triangles = 0`: no
    /// wall).
    pub fn decimated(&self, host_us: u64, max_triangles: usize) -> Option<SceneUpdate> {
        if max_triangles == 0 {
            return None;
        }
        let mut at: std::collections::HashMap<[u32; 3], u32> = std::collections::HashMap::new();
        let mut positions = Vec::new();
        let welded: Vec<u32> = self
            .positions
            .iter()
            .map(|p| {
                *at.entry(p.map(f32::to_bits)).or_insert_with(|| {
                    positions.push(*p);
                    positions.len() as u32 - 1
                })
            })
            .collect();
        let indices: Vec<u32> = self
            .triangles
            .iter()
            .flat_map(|t| t.map(|i| welded[i as usize]))
            .collect();
        let mut u = wall(host_us, &positions, &indices, max_triangles);
        u.entities.extend(lesions(host_us, &self.lesions));
        Some(u)
    }
}

/// The case's lesions where the bake put them (issue 13): each an entity `lesion-K` with a
/// sphere of its diameter at its apex, coloured by its kind, and its kind's name beside it.
pub fn lesions(host_us: u64, placed: &[crate::scene::lesions::Placed]) -> Vec<SceneEntity> {
    use crate::scene::lesions::LesionKind;
    use foxglove::schemas::{SpherePrimitive, TextPrimitive};
    placed
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let (r, g, b) = match l.kind {
                LesionKind::Polyp => (0.95, 0.75, 0.3),
                LesionKind::Ulcer => (0.95, 0.95, 0.9),
                LesionKind::Erosion => (0.9, 0.9, 0.55),
                LesionKind::Erythema => (0.9, 0.15, 0.2),
                LesionKind::Bleeding => (0.55, 0.0, 0.0),
            };
            let d = 2.0 * l.radius_mm * M;
            let mut e = entity(host_us, &format!("lesion-{k}"));
            e.spheres.push(SpherePrimitive {
                pose: pose(l.apex(), DQuat::IDENTITY),
                size: Some(Vector3 { x: d, y: d, z: d }),
                color: colour(r, g, b, 0.9),
            });
            e.texts.push(TextPrimitive {
                pose: pose(l.apex() + l.axis() * (l.radius_mm + 2.0), DQuat::IDENTITY),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: colour(1.0, 1.0, 1.0, 1.0),
                text: l.kind.name().into(),
            });
            e.metadata.push(foxglove::schemas::KeyValuePair {
                key: "at_mm".into(),
                value: format!("{:.1}", l.at_mm),
            });
            e
        })
        .collect()
}

/// The baked scene's lumen wall, decimated to at most `max_triangles` ([`WallSource`]; None
/// for 0).
pub fn wall_of(
    host_us: u64,
    scene: &crate::scene::BakedScene,
    max_triangles: usize,
) -> Option<SceneUpdate> {
    WallSource::of(scene).decimated(host_us, max_triangles)
}

/// The JPEG quality of the camera's frames.
const CAMERA_JPEG_QUALITY: u8 = 80;

/// A camera frame, compressed as JPEG (its alpha dropped), in the tip's frame; None if the
/// encoder fails.
pub fn camera(host_us: u64, image: &image::RgbaImage) -> Option<CompressedImage> {
    let rgb = image::DynamicImage::ImageRgba8(image.clone()).to_rgb8();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, CAMERA_JPEG_QUALITY)
        .encode_image(&rgb)
        .ok()?;
    Some(CompressedImage {
        timestamp: stamp(host_us),
        frame_id: TIP.into(),
        data: jpeg.into(),
        format: "jpeg".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn every_topic_has_the_sdks_protobuf_schema_of_its_name() {
        for (k, t) in Topic::ALL.into_iter().enumerate() {
            let s = schema(t);
            assert_eq!(s.name, TOPICS[k].1);
            if t == Topic::State {
                assert_eq!((s.encoding.as_str(), t.encoding()), ("jsonschema", "json"));
                let v: serde_json::Value = serde_json::from_slice(&s.data).unwrap();
                assert_eq!(v["properties"]["comfort_n"]["type"], "number");
                continue;
            }
            assert_eq!(
                (s.encoding.as_str(), t.encoding()),
                ("protobuf", "protobuf")
            );
            // a FileDescriptorSet that names the message
            let set = prost_types::FileDescriptorSet::decode(&*s.data).unwrap();
            assert!(
                set.file
                    .iter()
                    .flat_map(|f| f.message_type.iter())
                    .any(|m| Some(m.name()) == s.name.strip_prefix("foxglove.")),
                "{}",
                s.name
            );
        }
    }

    #[test]
    fn a_lesion_is_a_sphere_of_its_diameter_at_its_apex_named_by_its_kind() {
        use crate::scene::lesions::{LesionKind, Placed};
        let placed = [Placed {
            kind: LesionKind::Polyp,
            centre: [10.0, 20.0, 30.0],
            axis: [0.0, 0.0, 1.0],
            radius_mm: 4.0,
            relief_mm: 2.4,
            at_mm: 250.0,
        }];
        let e = lesions(7, &placed);
        assert_eq!(e.len(), 1);
        assert_eq!(
            (e[0].id.as_str(), e[0].frame_id.as_str()),
            ("lesion-0", WORLD)
        );
        let s = &e[0].spheres[0];
        let p = s.pose.as_ref().unwrap().position.as_ref().unwrap();
        assert!(
            (p.x - 0.010).abs() < 1e-12 && (p.z - 0.0324).abs() < 1e-12,
            "{p:?}"
        );
        assert!((s.size.as_ref().unwrap().x - 0.008).abs() < 1e-12);
        assert_eq!(e[0].texts[0].text, "polyp");
        assert!(lesions(7, &[]).is_empty());
    }

    #[test]
    fn the_tip_is_placed_in_metres_and_decodes_as_it_was_built() {
        let at = DAffine3::from_rotation_translation(
            DQuat::from_rotation_z(0.5),
            DVec3::new(10.0, -20.0, 300.0),
        );
        let bytes = encode(&tip(1_500_000, &at));
        let t = FrameTransform::decode(&*bytes).unwrap();
        assert_eq!(
            (t.parent_frame_id.as_str(), t.child_frame_id.as_str()),
            (WORLD, TIP)
        );
        let p = t.translation.unwrap();
        assert!(
            (p.x - 0.010).abs() < 1e-12 && (p.y + 0.020).abs() < 1e-12 && (p.z - 0.3).abs() < 1e-12
        );
        let q = t.rotation.unwrap();
        assert!((q.z - (0.25f64).sin()).abs() < 1e-12 && (q.w - (0.25f64).cos()).abs() < 1e-12);
        let s = t.timestamp.unwrap();
        assert_eq!((s.sec(), s.nsec()), (1, 500_000_000));
    }

    #[test]
    fn the_force_arrow_points_along_the_push_and_is_as_long_as_the_force() {
        let at = DAffine3::from_translation(DVec3::new(0.0, 0.0, 100.0));
        let c = Contact {
            in_contact: true,
            depth_mm: 1.0,
            normal_world: DVec3::new(0.0, 2.0, 0.0),
            ..Default::default()
        };
        let u = SceneUpdate::decode(&*encode(&force(0, &at, &c, 2.0))).unwrap();
        let a = u.entities[0].arrows[0];
        assert!((a.shaft_length + a.head_length - 0.020).abs() < 1e-12);
        // +x turned onto +y
        let q = a.pose.unwrap().orientation.unwrap();
        let dir = DQuat::from_xyzw(q.x, q.y, q.z, q.w) * DVec3::X;
        assert!((dir - DVec3::Y).length() < 1e-9, "{dir}");
        assert!((a.pose.unwrap().position.unwrap().z - 0.1).abs() < 1e-12);
        // out of contact, or no force, or a force that is no number: the arrow is deleted
        for (c, f) in [(Contact::default(), 2.0), (c, 0.0), (c, f64::NAN)] {
            let u = force(0, &at, &c, f);
            assert!(u.entities.is_empty() && u.deletions[0].id == "force");
        }
    }

    #[test]
    fn the_tube_is_a_line_of_its_diameter_through_its_points() {
        let curve = TubeCurve {
            points: (0..10)
                .map(|k| DVec3::new(0.0, 0.0, k as f64 * 10.0))
                .collect(),
            tangents: vec![DVec3::Z; 10],
            normals: vec![DVec3::X; 10],
            tail_points: 6,
            radius_mm: 4.5,
        };
        let u = SceneUpdate::decode(&*encode(&tube(0, &curve))).unwrap();
        let lines = &u.entities[0].lines;
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].points.len() + lines[1].points.len(), 11);
        assert!((lines[0].thickness - 0.009).abs() < 1e-12);
        assert!((lines[1].points.last().unwrap().z - 0.09).abs() < 1e-12);
    }

    #[test]
    fn the_wall_is_decimated_to_its_limit_and_keeps_only_used_vertices() {
        // a grid of 40×40 quads: 3200 triangles
        let n = 41;
        let positions: Vec<[f32; 3]> = (0..n * n)
            .map(|k| [(k % n) as f32, (k / n) as f32, ((k % n) as f32 * 0.3).sin()])
            .collect();
        let mut indices = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let i = (y * n + x) as u32;
                indices.extend([
                    i,
                    i + 1,
                    i + n as u32,
                    i + 1,
                    i + n as u32 + 1,
                    i + n as u32,
                ]);
            }
        }
        let u = wall(0, &positions, &indices, 800);
        let t = &u.entities[0].triangles[0];
        assert!(
            t.indices.len() / 3 <= 800 && t.indices.len() / 3 > 100,
            "{}",
            t.indices.len()
        );
        assert!(t.indices.iter().all(|&i| (i as usize) < t.points.len()));
        assert!(t.points.len() < positions.len());
        // under the limit it is kept whole
        let u = wall(0, &positions, &indices, 10_000);
        assert_eq!(u.entities[0].triangles[0].indices.len(), indices.len());
        // a limit of 0 is no wall at all (`foxglove_wall_triangles = 0`), not the whole mesh
        let source = WallSource {
            positions: positions.clone(),
            triangles: indices.chunks(3).map(|t| [t[0], t[1], t[2]]).collect(),
            lesions: Vec::new(),
        };
        assert!(source.decimated(0, 0).is_none());
        let d = source.decimated(0, 800).unwrap();
        assert!(d.entities[0].triangles[0].indices.len() / 3 <= 800);
    }
}
