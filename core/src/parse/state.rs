//! pbrt's graphics state: the CTM and its stack, named coordinate systems, named
//! materials and textures, and object definitions.
//!
//! Owns pbrt-v4's transform conventions (every transform directive post-multiplies the
//! CTM: `ctm = ctm * T`; `Transform` numbers are column-major; `LookAt` yields
//! camera-from-world) and the scoping rules of `AttributeBegin`/`End` (everything in
//! [`GraphicsState`]), `TransformBegin`/`End` (the CTM only) and `ObjectBegin`/`End`.
//! Named materials, textures, coordinate systems and objects are global, as in pbrt-v4.
//! It must not turn directives into description parts.

use std::collections::HashMap;

use glam::{Mat4, Vec3};

use super::ParseError;
use super::lexer::FileLoc;
use crate::description::{AreaLightDesc, ShapeDesc};

/// What `AttributeBegin` saves and `AttributeEnd` restores.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct GraphicsState {
    /// Current transformation matrix: object → world (→ camera before `WorldBegin`).
    pub(crate) ctm: Mat4,
    /// Toggled by `ReverseOrientation`.
    pub(crate) reverse_orientation: bool,
    /// Material index for the next shapes; `None` is pbrt's default (diffuse 0.5), which
    /// is only added to the description when a shape uses it.
    pub(crate) material: Option<u32>,
    /// Set by `AreaLightSource`; every following shape in scope emits.
    pub(crate) area_light: Option<AreaLightDesc>,
    /// `MediumInterface`'s inside medium for the next shapes (`None`: vacuum).
    pub(crate) inside_medium: Option<u32>,
    /// `MediumInterface`'s outside medium for the next shapes and the camera.
    pub(crate) outside_medium: Option<u32>,
}

impl Default for GraphicsState {
    fn default() -> Self {
        Self {
            ctm: Mat4::IDENTITY,
            reverse_orientation: false,
            material: None,
            area_light: None,
            inside_medium: None,
            outside_medium: None,
        }
    }
}

/// Which directive opened a scope; closing it with the wrong one is an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Scope {
    /// `AttributeBegin`: the whole graphics state.
    Attribute,
    /// `TransformBegin` (deprecated in pbrt-v4): the CTM only.
    Transform,
    /// `ObjectBegin`: an attribute scope that also collects shapes.
    Object,
}

impl Scope {
    fn opener(self) -> &'static str {
        match self {
            Scope::Attribute => "AttributeBegin",
            Scope::Transform => "TransformBegin",
            Scope::Object => "ObjectBegin",
        }
    }
}

/// A float texture as far as rayfarm can use it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum FloatTexture {
    /// `constant`: usable wherever a float is.
    Constant(f32),
    /// Anything else, as an index into the description's textures (channels equal).
    Index(u32),
}

/// An object being defined between `ObjectBegin` and `ObjectEnd`.
#[derive(Clone, Debug)]
pub(crate) struct ObjectDef {
    /// Its name.
    pub(crate) name: String,
    /// Its shapes with their CTM at definition as `world_from_object`.
    pub(crate) shapes: Vec<ShapeDesc>,
}

/// The graphics state and the global named tables.
#[derive(Debug, Default)]
pub(crate) struct State {
    /// The current graphics state.
    pub(crate) gs: GraphicsState,
    /// Saved states with the scope and location that saved them.
    stack: Vec<(Scope, GraphicsState, FileLoc)>,
    /// `CoordinateSystem` names (plus "camera" and "world").
    pub(crate) named_coord: HashMap<String, Mat4>,
    /// `MakeNamedMaterial` names → material index.
    pub(crate) named_materials: HashMap<String, u32>,
    /// `MakeNamedMedium` names → medium index (`None`: a type that stands for vacuum).
    pub(crate) named_media: HashMap<String, Option<u32>>,
    /// `Texture "name" "spectrum"` → texture index.
    pub(crate) spectrum_textures: HashMap<String, u32>,
    /// `Texture "name" "float"`.
    pub(crate) float_textures: HashMap<String, FloatTexture>,
    /// Finished object definitions.
    pub(crate) objects: HashMap<String, Vec<ShapeDesc>>,
    /// The object being defined, if inside `ObjectBegin`.
    pub(crate) current_object: Option<ObjectDef>,
    /// `ActiveTransform`: whether transform directives apply to the start time (the only
    /// one rayfarm keeps; motion blur is not supported).
    pub(crate) start_active: bool,
}

impl State {
    /// A fresh state: identity CTM, start time active.
    pub(crate) fn new() -> Self {
        Self {
            start_active: true,
            ..Default::default()
        }
    }

    /// Saves the graphics state for `scope`.
    pub(crate) fn push(&mut self, scope: Scope, loc: FileLoc) {
        self.stack.push((scope, self.gs.clone(), loc));
    }

    /// Restores what the matching `push` saved.
    pub(crate) fn pop(
        &mut self,
        scope: Scope,
        loc: &FileLoc,
        closer: &str,
    ) -> Result<(), ParseError> {
        match self.stack.last() {
            None => Err(loc.error(format!("{closer} without a matching {}", scope.opener()))),
            Some((open, _, open_loc)) if *open != scope => Err(loc.error(format!(
                "{closer} closes the {} at {open_loc}",
                open.opener()
            ))),
            Some(_) => {
                let (_, saved, _) = self.stack.pop().expect("checked");
                match scope {
                    Scope::Transform => self.gs.ctm = saved.ctm,
                    Scope::Attribute | Scope::Object => self.gs = saved,
                }
                Ok(())
            }
        }
    }

    /// How many scopes are open.
    pub(crate) fn depth(&self) -> usize {
        self.stack.len()
    }

    /// The innermost open scope, for the "unclosed at end of file" check.
    pub(crate) fn open_scope(&self) -> Option<(&'static str, &FileLoc)> {
        self.stack.last().map(|(s, _, loc)| (s.opener(), loc))
    }

    /// Post-multiplies the CTM by `t` (pbrt's `ctm = ctm * T`).
    pub(crate) fn concat(&mut self, t: Mat4) {
        if self.start_active {
            self.gs.ctm *= t;
        }
    }

    /// Replaces the CTM.
    pub(crate) fn set_ctm(&mut self, t: Mat4) {
        if self.start_active {
            self.gs.ctm = t;
        }
    }
}

/// pbrt's `Translate dx dy dz`.
pub(crate) fn translate(d: Vec3) -> Mat4 {
    Mat4::from_translation(d)
}

/// pbrt's `Scale sx sy sz`.
pub(crate) fn scale(s: Vec3) -> Mat4 {
    Mat4::from_scale(s)
}

/// pbrt's `Rotate angle x y z`: `angle` degrees about `axis`, counter-clockwise when
/// looking down the axis towards the origin (the usual right-hand rule).
pub(crate) fn rotate(angle_deg: f32, axis: Vec3) -> Option<Mat4> {
    let a = axis.try_normalize()?;
    Some(Mat4::from_axis_angle(a, angle_deg.to_radians()))
}

/// pbrt's `LookAt`: camera-from-world for a camera at `eye` looking at `look` (pbrt's
/// left-handed camera space: +z forward, +y up, +x = normalize(up × forward)).
pub(crate) fn look_at(eye: Vec3, look: Vec3, up: Vec3) -> Result<Mat4, &'static str> {
    let dir = (look - eye)
        .try_normalize()
        .ok_or("the eye and look points coincide")?;
    let up = up.try_normalize().ok_or("the up vector is zero")?;
    let right = up
        .cross(dir)
        .try_normalize()
        .ok_or("the up vector is parallel to the view direction")?;
    let new_up = dir.cross(right);
    let world_from_camera = Mat4::from_cols(
        right.extend(0.0),
        new_up.extend(0.0),
        dir.extend(0.0),
        eye.extend(1.0),
    );
    Ok(world_from_camera.inverse())
}

/// pbrt's `Transform`/`ConcatTransform` numbers: pbrt reads them row by row and then
/// transposes, so the 16 numbers are the matrix in column-major order.
pub(crate) fn from_pbrt_numbers(m: [f32; 16]) -> Mat4 {
    Mat4::from_cols_array(&m)
}

/// Whether `m` is finite and invertible.
pub(crate) fn is_invertible(m: &Mat4) -> bool {
    m.is_finite() && m.determinant() != 0.0 && m.inverse().is_finite()
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use super::*;

    fn loc() -> FileLoc {
        FileLoc {
            file: Arc::from(Path::new("s.pbrt")),
            line: 1,
            column: 1,
        }
    }

    #[test]
    fn transform_numbers_are_column_major() {
        let mut m = [0.0; 16];
        m[0] = 1.0;
        m[5] = 1.0;
        m[10] = 1.0;
        m[15] = 1.0;
        m[12] = 3.0;
        m[13] = 4.0;
        m[14] = 5.0;
        let t = from_pbrt_numbers(m);
        assert_eq!(t.transform_point3(Vec3::ZERO), Vec3::new(3.0, 4.0, 5.0));
    }

    #[test]
    fn look_at_matches_hand_computed_matrix() {
        // Eye at (0, 0, 5) looking at the origin, +y up: forward is -z, and pbrt's
        // right = up × forward = (0,1,0) × (0,0,-1) = (-1, 0, 0).
        let m = look_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y).unwrap();
        let expected = Mat4::from_cols_array_2d(&[
            [-1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 0.0],
            [0.0, 0.0, 5.0, 1.0],
        ]);
        assert!(m.abs_diff_eq(expected, 1e-6), "{m:?}");
        // The look point is straight ahead at distance 5.
        assert!(
            m.transform_point3(Vec3::ZERO)
                .abs_diff_eq(Vec3::new(0.0, 0.0, 5.0), 1e-6)
        );
    }

    #[test]
    fn look_at_rejects_degenerate_input() {
        assert!(look_at(Vec3::ZERO, Vec3::ZERO, Vec3::Y).is_err());
        assert!(look_at(Vec3::ZERO, Vec3::Y, Vec3::Y).is_err());
    }

    #[test]
    fn rotate_follows_the_right_hand_rule() {
        let r = rotate(90.0, Vec3::Z).unwrap();
        assert!(r.transform_vector3(Vec3::X).abs_diff_eq(Vec3::Y, 1e-6));
        assert!(rotate(10.0, Vec3::ZERO).is_none());
    }

    #[test]
    fn concat_post_multiplies() {
        let mut s = State::new();
        s.concat(translate(Vec3::new(1.0, 0.0, 0.0)));
        s.concat(scale(Vec3::splat(2.0)));
        // Scale applies first to the object, then the translation.
        assert_eq!(s.gs.ctm.transform_point3(Vec3::X), Vec3::new(3.0, 0.0, 0.0));
    }

    #[test]
    fn attribute_scope_restores_everything_transform_scope_only_the_ctm() {
        let mut s = State::new();
        s.push(Scope::Attribute, loc());
        s.gs.reverse_orientation = true;
        s.concat(translate(Vec3::X));
        s.pop(Scope::Attribute, &loc(), "AttributeEnd").unwrap();
        assert_eq!(s.gs, GraphicsState::default());

        s.push(Scope::Transform, loc());
        s.gs.reverse_orientation = true;
        s.concat(translate(Vec3::X));
        s.pop(Scope::Transform, &loc(), "TransformEnd").unwrap();
        assert_eq!(s.gs.ctm, Mat4::IDENTITY);
        assert!(s.gs.reverse_orientation);
    }

    #[test]
    fn mismatched_scopes_are_errors() {
        let mut s = State::new();
        assert!(s.pop(Scope::Attribute, &loc(), "AttributeEnd").is_err());
        s.push(Scope::Transform, loc());
        let err = s.pop(Scope::Attribute, &loc(), "AttributeEnd").unwrap_err();
        assert!(err.message.contains("TransformBegin"), "{err}");
    }
}
