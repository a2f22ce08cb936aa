//! Directives → description parts: the [`Builder`] and its dispatch on directive names.
//!
//! Owns reading each directive's arguments, the transform and scoping directives, object
//! instancing, `Include` and `Import`, named materials used before their definition
//! (pbrt-v4 resolves names once the scene is read), and the checks of where a directive
//! may appear. Cameras and
//! other rendering options live in `options.rs`, materials and textures in
//! `materials.rs`, shapes and lights in `shapes.rs`. It must not read mesh files itself
//! (`ply.rs`, `obj.rs` do).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Mat4, Vec3};

use super::args::{expect_matrix, expect_numbers, expect_string, expect_word, skip_value};
use super::lexer::{FileLoc, Lexer, Token, TokenKind};
use super::params::ParamList;
use super::state::{self, ObjectDef, Scope, State};
use super::{ParseError, Parsed};
use crate::description::{
    AssetId, AssetStore, CameraDesc, FilmDesc, FilterDesc, IntegratorDesc, LightDesc, MaterialDesc,
    MediumDesc, MediumInterfaceDesc, SamplerDesc, SceneDescription, ShapeDesc, ShapeKind,
    TextureDesc,
};

/// Deepest `Include` nesting accepted (a cycle would otherwise recurse forever).
const MAX_INCLUDE_DEPTH: u32 = 32;

/// `name` (from a scene file) resolved inside `root`, the bundle's directory: refused
/// when absolute, when its `..` climb out of `root`, or when it exists and a symbolic
/// link takes it out. A submitted scene may carry only its own files.
pub(crate) fn confined(root: &Path, name: &str) -> Result<PathBuf, String> {
    use std::path::Component;
    let outside = |why: &str| {
        Err(format!(
            "\"{name}\": {why}; a submitted scene may use only files inside its directory {}",
            root.display()
        ))
    };
    let mut rel = PathBuf::new();
    for c in Path::new(name).components() {
        match c {
            Component::Normal(part) => rel.push(part),
            Component::CurDir => {}
            Component::ParentDir => {
                if !rel.pop() {
                    return outside("climbs out of the scene's directory");
                }
            }
            Component::RootDir | Component::Prefix(_) => return outside("is an absolute path"),
        }
    }
    let path = root.join(&rel);
    if let (Ok(real), Ok(real_root)) = (path.canonicalize(), root.canonicalize())
        && !real.starts_with(&real_root)
    {
        return outside("is a link to a file outside the scene's directory");
    }
    Ok(path)
}

/// Accumulates a scene while directives are read.
pub(crate) struct Builder {
    /// Graphics state and named tables.
    pub(crate) state: State,
    /// Directory that relative file names (Include, plymesh) resolve against: the
    /// directory of the first file, as in pbrt-v4.
    pub(crate) base_dir: PathBuf,
    /// Substitutions and ignored input, each starting with file:line:col.
    pub(crate) warnings: Vec<String>,
    /// Every mesh read so far, by content hash.
    pub(crate) assets: AssetStore,
    /// Mesh files already read (each is read once however often it is used).
    pub(crate) mesh_files: HashMap<PathBuf, Vec<ShapeKind>>,
    /// Image files already read, with the kind of file each was.
    pub(crate) image_files: HashMap<
        PathBuf,
        (
            AssetId,
            crate::texture::ImageFormat,
            crate::texture::Verified,
        ),
    >,
    /// `measured` materials' files read so far, by resolved path.
    pub(crate) measured_files: HashMap<PathBuf, AssetId>,
    /// After `WorldBegin`.
    pub(crate) in_world: bool,
    /// Set by `Camera`.
    pub(crate) camera: Option<CameraDesc>,
    /// The outside medium current at `Camera`.
    pub(crate) camera_medium: Option<u32>,
    /// `MakeNamedMedium`s, indexed by `MediumInterfaceDesc`.
    pub(crate) media: Vec<MediumDesc>,
    /// Set by `Film`.
    pub(crate) film: Option<FilmDesc>,
    /// Set by `Sampler`.
    pub(crate) sampler: Option<SamplerDesc>,
    /// Set by `PixelFilter`.
    pub(crate) filter: Option<FilterDesc>,
    /// Set by `Integrator`.
    pub(crate) integrator: Option<IntegratorDesc>,
    /// `Film "float maxcomponentvalue"` (pbrt-v4's place for it): used when the
    /// `Integrator` gives none.
    pub(crate) film_max_component_value: Option<f32>,
    /// The camera's shutter interval, which scales the film's imaging ratio (pbrt-v4's
    /// exposure time; 1 without a `Camera`).
    pub(crate) exposure_time: f32,
    /// Description textures, indexed by `RgbTexture::Texture`.
    pub(crate) textures: Vec<TextureDesc>,
    /// What a lookup of each of the first textures costs, for the next one's check.
    pub(crate) texture_costs: Vec<crate::texture::Cost>,
    /// Description materials, indexed by `ShapeDesc::material`.
    pub(crate) materials: Vec<MaterialDesc>,
    /// Index of pbrt's default material once a shape has used it.
    default_material: Option<u32>,
    /// Named materials used (`NamedMaterial`) before any `MakeNamedMaterial` of theirs:
    /// the index that stands for each until it is defined, and where it was first used.
    pending_materials: HashMap<String, (u32, FileLoc)>,
    /// World shapes (instances already flattened).
    pub(crate) shapes: Vec<ShapeDesc>,
    /// Lights not bound to shapes.
    pub(crate) lights: Vec<LightDesc>,
    /// Spectra the file gave, referenced by index from lights and materials.
    pub(crate) spectra: Vec<crate::spectrum::Spectrum>,
    include_depth: u32,
    /// The film's `diagonal` (mm), which a realistic camera's film has.
    pub(crate) film_diagonal: f32,
    /// `Include`s and `Import`s read so far, at any depth ([`crate::bounds::MAX_INCLUDES`]).
    includes: u32,
    /// Most shapes the scene may hold: [`crate::bounds::MAX_SHAPES`] (tests lower it).
    pub(crate) max_shapes: usize,
    /// Most bytes a `.gz` file may decompress to: [`crate::bounds::MAX_GUNZIPPED_BYTES`]
    /// (tests lower it).
    pub(crate) max_gunzipped: u64,
    /// Set for a scene that is submitted as a bundle: every file it names must resolve
    /// inside this directory (the top-level file's), else an error (see [`confined`]).
    pub(crate) confine: Option<PathBuf>,
}

impl Builder {
    /// An empty builder resolving relative names against `base_dir`.
    pub(crate) fn new(base_dir: PathBuf) -> Self {
        Self {
            state: State::new(),
            base_dir,
            warnings: Vec::new(),
            assets: AssetStore::default(),
            mesh_files: HashMap::new(),
            image_files: HashMap::new(),
            measured_files: HashMap::new(),
            in_world: false,
            camera: None,
            camera_medium: None,
            media: Vec::new(),
            film: None,
            sampler: None,
            filter: None,
            integrator: None,
            film_max_component_value: None,
            exposure_time: 1.0,
            textures: Vec::new(),
            texture_costs: Vec::new(),
            materials: Vec::new(),
            default_material: None,
            pending_materials: HashMap::new(),
            shapes: Vec::new(),
            lights: Vec::new(),
            spectra: Vec::new(),
            include_depth: 0,
            film_diagonal: 35.0,
            includes: 0,
            max_shapes: crate::bounds::MAX_SHAPES,
            max_gunzipped: crate::bounds::MAX_GUNZIPPED_BYTES,
            confine: None,
        }
    }

    /// Resolves a file name from the scene against [`Builder::base_dir`]; in a bundle,
    /// refuses one outside it (the message quotes the name).
    pub(crate) fn resolve(&self, name: &str) -> Result<PathBuf, String> {
        if let Some(root) = &self.confine {
            return confined(root, name);
        }
        let p = Path::new(name);
        Ok(if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base_dir.join(p)
        })
    }

    /// Pushes a warning at `loc`.
    pub(crate) fn warn(&mut self, loc: &FileLoc, message: impl std::fmt::Display) {
        self.warnings.push(loc.warning(message));
    }

    /// Reads every directive of `src` (whose locations name `file`).
    pub(crate) fn parse_source(&mut self, src: &str, file: &Path) -> Result<(), ParseError> {
        self.parse_directives(&mut Lexer::new(src, Arc::from(file)))
    }

    /// Reads the directives of `lexer`'s own text (an included file's last directive may
    /// take parameters from its includer's text: see [`Lexer::included`]).
    fn parse_directives(&mut self, lexer: &mut Lexer<'_>) -> Result<(), ParseError> {
        while !lexer.own_text_done()? {
            let tok = lexer.next_token()?.expect("own text not done");
            if tok.kind != TokenKind::Word {
                return Err(lexer
                    .loc(&tok)
                    .error(format!("expected a directive, found {}", tok.describe())));
            }
            self.directive(lexer, tok)?;
        }
        Ok(())
    }

    /// Reads the file `path` named by an `Include` at `loc` (or an `Import`): an `Include`
    /// passes its file's lexer as `includer`, whose tokens follow the file's (pbrt-v4 splices
    /// the included tokens into the stream), an `Import` none.
    fn include(
        &mut self,
        path: &Path,
        loc: &FileLoc,
        includer: Option<&mut Lexer<'_>>,
    ) -> Result<(), ParseError> {
        if self.include_depth >= MAX_INCLUDE_DEPTH {
            return Err(loc.error(format!(
                "Include nested deeper than {MAX_INCLUDE_DEPTH} (a cycle?)"
            )));
        }
        if self.includes >= crate::bounds::MAX_INCLUDES {
            return Err(loc.error(format!(
                "more than {} Include and Import directives in one scene (each reads its file again)",
                crate::bounds::MAX_INCLUDES
            )));
        }
        self.includes += 1;
        let src = super::gz::read_text(path, self.max_gunzipped)
            .map_err(|e| loc.error(format!("cannot read \"{}\": {e}", path.display())))?;
        self.include_depth += 1;
        let file: Arc<Path> = Arc::from(path);
        let result = match includer {
            Some(includer) => self.parse_directives(&mut Lexer::included(&src, file, includer)),
            None => self.parse_directives(&mut Lexer::new(&src, file)),
        };
        self.include_depth -= 1;
        result
    }

    /// Reads the file `path` named by an `Import` at `loc`: as pbrt-v4 does, it is read
    /// with a copy of the graphics state, so that what it defines (shapes, named
    /// materials, textures, objects) is kept and its transforms and current material are
    /// not. It must close every scope it opens.
    fn import(&mut self, path: &Path, loc: &FileLoc) -> Result<(), ParseError> {
        let saved = self.state.gs.clone();
        let depth = self.state.depth();
        self.include(path, loc, None)?;
        if self.state.depth() != depth {
            let (opener, open) = self.state.open_scope().expect("deeper than before");
            return Err(open.error(format!(
                "{opener} is not closed by the end of the file Import'ed at {loc}"
            )));
        }
        self.state.gs = saved;
        Ok(())
    }

    /// The material index of the named material `name` used at `loc`: its own, or, before
    /// it is defined, one that stands for it until `MakeNamedMaterial` gives it (pbrt-v4
    /// resolves named materials once the whole scene is read).
    pub(crate) fn named_material_index(&mut self, name: &str, loc: &FileLoc) -> u32 {
        if let Some(&i) = self.state.named_materials.get(name) {
            return i;
        }
        if let Some((i, _)) = self.pending_materials.get(name) {
            return *i;
        }
        self.materials.push(super::materials::default_material());
        let i = (self.materials.len() - 1) as u32;
        self.pending_materials
            .insert(name.to_string(), (i, loc.clone()));
        i
    }

    fn directive(&mut self, lx: &mut Lexer<'_>, tok: Token<'_>) -> Result<(), ParseError> {
        let loc = lx.loc(&tok);
        let name = tok.text;
        match name {
            "Include" => {
                let (file, _) = expect_string(lx, name)?;
                let path = self
                    .resolve(&file)
                    .map_err(|m| loc.error(format!("{name} {m}")))?;
                self.include(&path, &loc, Some(lx))?;
            }
            "Import" => {
                let (file, _) = expect_string(lx, name)?;
                if !self.in_world {
                    return Err(loc.error("Import is only allowed after WorldBegin"));
                }
                let path = self
                    .resolve(&file)
                    .map_err(|m| loc.error(format!("{name} {m}")))?;
                self.import(&path, &loc)?;
            }
            "AttributeBegin" => self.state.push(Scope::Attribute, loc),
            "AttributeEnd" => self.state.pop(Scope::Attribute, &loc, name)?,
            "TransformBegin" => self.state.push(Scope::Transform, loc),
            "TransformEnd" => self.state.pop(Scope::Transform, &loc, name)?,
            "Identity" => self.state.set_ctm(Mat4::IDENTITY),
            "Translate" => {
                let [x, y, z] = expect_numbers::<3>(lx, name)?;
                self.state.concat(state::translate(Vec3::new(x, y, z)));
            }
            "Scale" => {
                let [x, y, z] = expect_numbers::<3>(lx, name)?;
                self.state.concat(state::scale(Vec3::new(x, y, z)));
            }
            "Rotate" => {
                let [angle, x, y, z] = expect_numbers::<4>(lx, name)?;
                let r = state::rotate(angle, Vec3::new(x, y, z))
                    .ok_or_else(|| loc.error("Rotate about a zero axis"))?;
                self.state.concat(r);
            }
            "LookAt" => {
                let v = expect_numbers::<9>(lx, name)?;
                let m = state::look_at(
                    Vec3::new(v[0], v[1], v[2]),
                    Vec3::new(v[3], v[4], v[5]),
                    Vec3::new(v[6], v[7], v[8]),
                )
                .map_err(|why| loc.error(format!("LookAt: {why}")))?;
                self.state.concat(m);
            }
            "Transform" => {
                let m = expect_matrix(lx, name)?;
                self.state.set_ctm(state::from_pbrt_numbers(m));
            }
            "ConcatTransform" => {
                let m = expect_matrix(lx, name)?;
                self.state.concat(state::from_pbrt_numbers(m));
            }
            "CoordinateSystem" => {
                let (n, _) = expect_string(lx, name)?;
                self.state.named_coord.insert(n, self.state.gs.ctm);
            }
            "CoordSysTransform" => {
                let (n, nloc) = expect_string(lx, name)?;
                match self.state.named_coord.get(&n) {
                    Some(m) => {
                        let m = *m;
                        self.state.set_ctm(m);
                    }
                    None => self.warn(
                        &nloc,
                        format!("unknown coordinate system \"{n}\"; CTM unchanged"),
                    ),
                }
            }
            "ActiveTransform" => {
                let t = expect_word(lx, name)?;
                match t.text {
                    "All" => self.state.start_active = true,
                    "StartTime" => {
                        self.state.start_active = true;
                        self.warn(
                            &loc,
                            "motion blur is not supported: start-time transforms are used for the whole shutter",
                        );
                    }
                    "EndTime" => {
                        self.state.start_active = false;
                        self.warn(
                            &loc,
                            "motion blur is not supported: end-time transforms are ignored",
                        );
                    }
                    other => {
                        return Err(lx.loc(&t).error(format!(
                            "expected All, StartTime or EndTime after ActiveTransform, found '{other}'"
                        )));
                    }
                }
            }
            "TransformTimes" => {
                expect_numbers::<2>(lx, name)?;
                self.warn(&loc, "TransformTimes ignored: motion blur is not supported");
            }
            "ReverseOrientation" => {
                self.state.gs.reverse_orientation = !self.state.gs.reverse_orientation;
            }
            "WorldBegin" => {
                if self.in_world {
                    return Err(loc.error("WorldBegin given twice"));
                }
                self.in_world = true;
                self.state.gs.ctm = Mat4::IDENTITY;
                self.state
                    .named_coord
                    .insert("world".into(), Mat4::IDENTITY);
            }
            "WorldEnd" => self.warn(&loc, "WorldEnd is a pbrt-v3 directive; ignored"),
            "Camera" | "Film" | "Sampler" | "PixelFilter" | "Integrator" | "Accelerator" => {
                if self.in_world {
                    return Err(loc.error(format!("{name} must come before WorldBegin")));
                }
                let (ty, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                let what = format!("{name} \"{ty}\"");
                match name {
                    "Camera" => {
                        self.camera(&ty, &params, &loc)?;
                        self.camera_medium = self.state.gs.outside_medium;
                    }
                    "Film" => self.film(&ty, &params, &loc)?,
                    "Sampler" => self.sampler(&ty, &params, &loc)?,
                    "PixelFilter" => self.pixel_filter(&ty, &params, &loc)?,
                    "Integrator" => self.integrator_directive(&ty, &params, &loc)?,
                    _ => {
                        params.mark_all_used();
                        self.warn(
                            &loc,
                            format!("{what} ignored: rayfarm always builds its own BVH"),
                        );
                    }
                }
                params.report_unused(&what, &mut self.warnings);
            }
            "Option" => {
                let (opt, _) = expect_string(lx, name)?;
                // The value follows as one bare or bracketed value.
                skip_value(lx, name)?;
                self.warn(&loc, format!("Option \"{opt}\" ignored"));
            }
            "ColorSpace" => {
                let (cs, _) = expect_string(lx, name)?;
                if cs != "srgb" {
                    self.warn(
                        &loc,
                        format!("ColorSpace \"{cs}\" ignored: rayfarm renders in linear sRGB"),
                    );
                }
            }
            "Attribute" => {
                let (target, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                params.mark_all_used();
                self.warn(
                    &loc,
                    format!(
                        "Attribute \"{target}\" ignored: give the parameters to each directive"
                    ),
                );
            }
            "MakeNamedMedium" => {
                let (n, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                self.make_named_medium(&n, &params, &loc)?;
            }
            "MediumInterface" => self.medium_interface(lx, &loc)?,
            "Shape" | "LightSource" | "AreaLightSource" | "Material" | "MakeNamedMaterial"
            | "NamedMaterial" | "Texture" | "ObjectBegin" | "ObjectEnd" | "ObjectInstance" => {
                if !self.in_world {
                    return Err(loc.error(format!("{name} is only allowed after WorldBegin")));
                }
                self.world_directive(lx, name, loc)?;
            }
            other => return Err(loc.error(format!("unknown directive '{other}'"))),
        }
        Ok(())
    }

    fn world_directive(
        &mut self,
        lx: &mut Lexer<'_>,
        name: &str,
        loc: FileLoc,
    ) -> Result<(), ParseError> {
        match name {
            "Shape" => {
                let (ty, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                self.room_for_shapes(1, &loc)?;
                let kinds = self.shape(&ty, &params, &loc)?;
                self.room_for_shapes(kinds.len(), &loc)?;
                let alpha = self.shape_alpha(&params)?;
                for kind in kinds {
                    self.add_shape(kind, alpha);
                }
                params.report_unused(&format!("Shape \"{ty}\""), &mut self.warnings);
            }
            "LightSource" => {
                let (ty, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                let light = self.light_source(&ty, &params, &loc)?;
                self.lights.push(light);
                params.report_unused(&format!("LightSource \"{ty}\""), &mut self.warnings);
            }
            "AreaLightSource" => {
                let (ty, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                self.state.gs.area_light = Some(self.area_light(&ty, &params, &loc)?);
                params.report_unused(&format!("AreaLightSource \"{ty}\""), &mut self.warnings);
            }
            "Material" => {
                let (ty, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                let index = self.material(&ty, &params, &loc)?;
                self.state.gs.material = Some(index);
                params.report_unused(&format!("Material \"{ty}\""), &mut self.warnings);
            }
            "MakeNamedMaterial" => {
                let (n, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                if self.state.named_materials.contains_key(&n) {
                    return Err(loc.error(format!("named material \"{n}\" redefined")));
                }
                let ty = params
                    .string("type")?
                    .ok_or_else(|| {
                        loc.error(format!("MakeNamedMaterial \"{n}\" needs a \"string type\""))
                    })?
                    .to_string();
                let index = self.material(&ty, &params, &loc)?;
                if let Some((stand_in, _)) = self.pending_materials.remove(&n) {
                    self.materials[stand_in as usize] = self.materials[index as usize].clone();
                }
                self.state.named_materials.insert(n.clone(), index);
                params.report_unused(&format!("MakeNamedMaterial \"{n}\""), &mut self.warnings);
            }
            "NamedMaterial" => {
                let (n, nloc) = expect_string(lx, name)?;
                let index = self.named_material_index(&n, &nloc);
                self.state.gs.material = Some(index);
            }
            "Texture" => {
                let (n, _) = expect_string(lx, name)?;
                let (ty, _) = expect_string(lx, name)?;
                let (class, _) = expect_string(lx, name)?;
                let params = ParamList::parse(lx)?;
                self.texture(&n, &ty, &class, &params, &loc)?;
                params.report_unused(&format!("Texture \"{n}\""), &mut self.warnings);
            }
            "ObjectBegin" => {
                let (n, _) = expect_string(lx, name)?;
                if let Some(def) = &self.state.current_object {
                    return Err(loc.error(format!(
                        "ObjectBegin \"{n}\" inside the definition of \"{}\"",
                        def.name
                    )));
                }
                self.state.push(Scope::Object, loc);
                self.state.current_object = Some(ObjectDef {
                    name: n,
                    shapes: Vec::new(),
                });
            }
            "ObjectEnd" => {
                self.state.pop(Scope::Object, &loc, name)?;
                let def = self
                    .state
                    .current_object
                    .take()
                    .expect("an Object scope was open");
                if self
                    .state
                    .objects
                    .insert(def.name.clone(), def.shapes)
                    .is_some()
                {
                    self.warn(&loc, format!("object \"{}\" redefined", def.name));
                }
            }
            "ObjectInstance" => {
                let (n, nloc) = expect_string(lx, name)?;
                if self.state.current_object.is_some() {
                    return Err(loc.error("ObjectInstance inside an object definition"));
                }
                let shapes = self
                    .state
                    .objects
                    .get(&n)
                    .ok_or_else(|| nloc.error(format!("object \"{n}\" is not defined")))?;
                self.room_for_shapes(shapes.len(), &loc)?;
                // pbrt-v4: world_from_object = CTM at the instance × CTM at the definition.
                let instance = self.state.gs.ctm;
                let placed: Vec<ShapeDesc> = shapes
                    .iter()
                    .map(|s| ShapeDesc {
                        world_from_object: instance * s.world_from_object,
                        ..s.clone()
                    })
                    .collect();
                self.shapes.extend(placed);
            }
            _ => unreachable!("dispatched by the caller"),
        }
        Ok(())
    }

    /// The material index for the next shape (adds pbrt's default when first needed).
    pub(crate) fn current_material(&mut self) -> u32 {
        if let Some(m) = self.state.gs.material {
            return m;
        }
        *self.default_material.get_or_insert_with(|| {
            self.materials.push(super::materials::default_material());
            (self.materials.len() - 1) as u32
        })
    }

    /// Refuses `more` shapes at `loc` when the scene would then hold more than
    /// [`Builder::max_shapes`] (world shapes and those of the open object definition).
    fn room_for_shapes(&self, more: usize, loc: &FileLoc) -> Result<(), ParseError> {
        let defined = self
            .state
            .current_object
            .as_ref()
            .map_or(0, |d| d.shapes.len());
        if self.shapes.len() + defined + more > self.max_shapes {
            return Err(loc.error(format!(
                "more than {} shapes once object instances are placed",
                self.max_shapes
            )));
        }
        Ok(())
    }

    /// Adds a shape with the current graphics state, to the world or the open object.
    pub(crate) fn add_shape(
        &mut self,
        kind: ShapeKind,
        alpha: Option<crate::description::FloatTexture>,
    ) {
        let shape = ShapeDesc {
            kind,
            world_from_object: self.state.gs.ctm,
            material: self.current_material(),
            area_light: self.state.gs.area_light.clone(),
            reverse_orientation: self.state.gs.reverse_orientation,
            alpha,
            medium_interface: self.medium_interface_now(),
        };
        match &mut self.state.current_object {
            Some(def) => def.shapes.push(shape),
            None => self.shapes.push(shape),
        }
    }

    /// The interface the next shape carries: only where its two sides differ.
    fn medium_interface_now(&self) -> Option<MediumInterfaceDesc> {
        let (inside, outside) = (self.state.gs.inside_medium, self.state.gs.outside_medium);
        (inside != outside).then_some(MediumInterfaceDesc { inside, outside })
    }

    /// Checks that every scope is closed and assembles the result.
    pub(crate) fn finish(mut self, file: &Path) -> Result<Parsed, ParseError> {
        if let Some((opener, loc)) = self.state.open_scope() {
            return Err(loc.error(format!("{opener} is never closed")));
        }
        if let Some((name, (_, loc))) = self.pending_materials.iter().min_by_key(|(_, (i, _))| *i) {
            return Err(loc.error(format!(
                "named material \"{name}\" is not defined (no MakeNamedMaterial \"{name}\" in the scene)"
            )));
        }
        let eof = FileLoc {
            file: Arc::from(file),
            line: 1,
            column: 1,
        };
        let mut camera = match self.camera.take() {
            Some(c) => c,
            None => self.default_camera(),
        };
        if let crate::description::CameraProjection::Realistic(r) = &mut camera.projection {
            r.film_diagonal_mm = self.film_diagonal;
        }
        let mut film = match self.film.take() {
            Some(f) => f,
            None => self.film_from("rgb", &ParamList::default(), &eof)?,
        };
        film.sensor.imaging_ratio *= self.exposure_time;
        let sampler = match self.sampler.take() {
            Some(s) => s,
            // pbrt-v4's default is "zsobol"; rayfarm's default sequence gives each pixel
            // the same (0,2) nets, faster, without zsobol's blue noise across pixels.
            None => self.sampler_from("sobol", &ParamList::default(), &eof)?,
        };
        let filter = match self.filter.take() {
            Some(f) => f,
            None => self.filter_from("gaussian", &ParamList::default(), &eof)?,
        };
        let mut integrator = match self.integrator.take() {
            Some(i) => i,
            None => self.integrator_from("volpath", &ParamList::default(), &eof)?,
        };
        integrator.max_component_value = integrator
            .max_component_value
            .or(self.film_max_component_value);
        let mut description = SceneDescription {
            camera,
            film,
            sampler,
            filter,
            integrator,
            textures: self.textures,
            materials: self.materials,
            shapes: self.shapes,
            lights: self.lights,
            assets: Vec::new(),
            spectra: self.spectra,
            media: self.media,
            camera_medium: self.camera_medium,
        };
        // Only what a shape, texture or material references travels with the scene.
        let asset_ids: Vec<AssetId> = description
            .referenced_assets()
            .into_iter()
            .map(|(id, _)| id)
            .collect();
        let assets = if asset_ids.len() == self.assets.ids().count() {
            self.assets
        } else {
            let mut kept = AssetStore::default();
            for id in &asset_ids {
                let bytes = self
                    .assets
                    .get(id)
                    .expect("inserted when the file was read");
                kept.insert_verified(*id, bytes.to_vec())
                    .expect("same bytes, same hash");
            }
            kept
        };
        description.assets = asset_ids;
        Ok(Parsed {
            description,
            assets,
            warnings: self.warnings,
        })
    }
}
