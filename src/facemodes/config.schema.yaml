$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  facemodes configuration. Every key has a default, so an empty file is a valid configuration.
  Units: millimetres, seconds, hertz, MPa, t/mm^3.
type: object
additionalProperties: false
properties:
  face:
    description: the embedded procedural faces used when no dataset is given
    type: object
    additionalProperties: false
    default: {}
    properties:
      actors:
        description: actor names; each gets its own procedural face shape (seeded by its position)
        type: array
        items: {type: string, pattern: "^[A-Za-z0-9_-]+$"}
        minItems: 1
        default: [actor1, actor2]
      nodes:
        description: node count of the FE surface
        type: integer
        minimum: 100
        maximum: 200000
        default: 3000
  phantom:
    description: the embedded capture session (facemodes phantom); its actors are face.actors
    type: object
    additionalProperties: false
    default: {}
    properties:
      seed: {type: integer, minimum: 0, default: 0}
      face:
        description: >-
          ict (the real face: ICT-FaceKit's identity modes and expression shapes, facemodes.capture.ict_face) or procedural
          (a simple, exactly known analytic face with smooth displacement fields, facemodes.capture.face and .expressions)
        enum: [ict, procedural]
        default: ict
      expressions:
        description: >-
          the phantom's expressions: on the real face smile, sad, surprise, anger, disgust, fear, blink, jaw_drop,
          pucker (facemodes.capture.ict_face.EXPRESSIONS) or any named in expression_shapes; on the procedural face smile,
          sad, surprise, anger, disgust
        type: array
        items: {type: string, pattern: "^[A-Za-z][A-Za-z0-9_]*$"}
        minItems: 1
        uniqueItems: true
        default: [smile, sad, surprise, anger]
      expression_shapes:
        description: >-
          more expressions for the real face (or new recipes for the built-in ones): name -> {kit shape: weight in
          [0, 1]}, e.g. {wink: {eyeBlink_L: 1.0}}; a shape ending _LR stands for its _L and _R halves
        type: object
        default: {}
        additionalProperties:
          type: object
          minProperties: 1
          additionalProperties: {type: number, minimum: 0, maximum: 1}
      takes:
        description: takes per expression
        type: integer
        minimum: 1
        maximum: 100
        default: 3
      variation:
        description: >-
          take-to-take variation of every feature's amplitude (real face: every expression shape's weight), relative
        type: number
        minimum: 0
        maximum: 1
        default: 0.08
      image_size:
        description: >-
          width and height of every image, px (the workflow's default; 1280 x 1024 measures about twice as finely:
          docs/benchmarks.md)
        type: array
        items: {type: integer, minimum: 64, maximum: 8192}
        minItems: 2
        maxItems: 2
        default: [640, 512]
      noise:
        description: sensor noise, grey levels (standard deviation)
        type: number
        minimum: 0
        maximum: 50
        default: 1.0
      head_motion_deg:
        description: a rigid head rotation per take of this size, degrees (0 = off)
        type: number
        minimum: 0
        maximum: 10
        default: 0.0
      head_motion_mm:
        description: a rigid head translation per take of this size, mm (0 = off)
        type: number
        minimum: 0
        maximum: 20
        default: 0.0
      frames:
        description: frames per image, boards' and face's (a burst of a still scene, each frame with its own sensor noise); more than 1 writes each image as a multi-page TIFF, which measurement averages
        type: integer
        minimum: 1
        maximum: 1000
        default: 1
      frames_per_take:
        description: >-
          0 (the default): every take a still pair; 2 or more: every take a sequence of that many frames (left/ and
          right/ folders of numbered frames; the real face only): the expression's onset, apex (the middle frame)
          and release, the head motion along with it, each frame with its own sensor noise, truth per frame
        type: integer
        minimum: 0
        maximum: 10000
        default: 0
      sequence_video:
        description: >-
          how a sequence take's frames are written: frames (left/ and right/ folders of PNG frames), lossless
          (left.mkv and right.mkv, FFV1: every grey level kept) or mp4 (left.mp4 and right.mp4, MPEG-4 Part 2:
          small, lossy)
        enum: [frames, lossless, mp4]
        default: frames
      fps:
        description: the sequence takes' frame rate, frames/s (recorded in truth.h5)
        type: number
        exclusiveMinimum: 0
        maximum: 1000
        default: 25.0
      boards:
        description: calibration board poses per board type
        type: integer
        minimum: 3
        maximum: 100
        default: 15
      camera:
        description: >-
          camera options preset, null = none; realistic = vignetting 0.3, gamma 2.2, contrast 0.7, lens blur 0.7 px,
          3 more grey levels of noise, JPEG 85; the camera options below override it where they differ from their
          defaults (docs/phantom.md)
        type: [string, "null"]
        enum: [realistic, null]
        default: null
      vignetting:
        description: camera option, brightness lost at the image corners (relative; 0 = off; docs/phantom.md)
        type: number
        minimum: 0
        maximum: 0.9
        default: 0.0
      gamma:
        description: camera option, the tone curve grey = 255 (grey / 255) ** (1 / gamma) (1 = linear, off)
        type: number
        minimum: 0.2
        maximum: 5
        default: 1.0
      contrast:
        description: camera option, grey levels scaled about the image mean (1 = off; 0.7 = low-contrast skin)
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 1.0
      lens_blur_px:
        description: camera option, Gaussian lens blur (standard deviation, px) on top of the phantom's 0.5 px (0 = off)
        type: number
        minimum: 0
        maximum: 3
        default: 0.0
      jpeg_quality:
        description: camera option, JPEG compression at this quality (null = off, lossless)
        type: [integer, "null"]
        minimum: 1
        maximum: 100
        default: null
  modes:
    type: object
    additionalProperties: false
    default: {}
    properties:
      n_modes: {type: integer, minimum: 1, maximum: 5000, default: 50}
      basis:
        description: >-
          shell (the natural modes of the face's shell model: thickness, material, border, softening below) or
          laplace-beltrami (the generic smooth basis: the surface's Laplace-Beltrami eigenfunctions, zero on the
          border, no material; what fit-model falls back on when the actor's takes are too few for a fitted shell
          to code a new expression better; docs/modal-basis.md)
        enum: [shell, laplace-beltrami]
        default: shell
      learned_directions:
        description: >-
          with basis laplace-beltrami: the first this many modes are the actor's takes' principal directions (area
          norm), the eigenfunctions with those taken out after them (0 = none; needs the takes, as a softening does)
        type: integer
        minimum: 0
        maximum: 1000
        default: 0
      solver:
        description: >-
          scipy (the reference, everywhere), calculix (ccx; refused up front where its element cannot hold the
          model), auto (calculix when ccx is on PATH and its expanded element holds the model, else scipy)
        enum: [scipy, calculix, auto]
        default: scipy
      boundary:
        description: >-
          the border's condition: clamped, pinned or free everywhere (free: the six rigid-body modes come first, at
          0 Hz), or mixed (modes.mixed says which part gets what)
        enum: [clamped, pinned, free, mixed]
        default: clamped
      mixed:
        description: a border in two parts, split at a height below the nose tip (along thickness.up)
        type: object
        additionalProperties: false
        default: {}
        properties:
          upper: {description: "the border above the split (forehead, temples)", enum: [clamped, pinned, free], default: clamped}
          lower: {description: "the border below it (chin, jaw)", enum: [clamped, pinned, free], default: free}
          below_nose_tip_mm: {description: "the split's height below the nose tip, mm", type: number, default: 20.0}
      bending_factor:
        description: >-
          multiplies the bending stiffness alone (the membrane/bending balance; 1 = a homogeneous shell; f is the
          same model as thickness times sqrt(f) with E and density divided by sqrt(f))
        type: number
        exclusiveMinimum: 0
        default: 1.0
      softening:
        description: >-
          lowers the shell's stiffness along the actor's own takes (their displacements, which modes then reads):
          a motion in their span costs about (1 - softening) of its shell energy (see softening_weighting), others
          the same (0 = the plain shell; docs/modal-basis.md). Needs the scipy solver (its modes' rotations)
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
      softening_weighting:
        description: >-
          how the softening is shared among the takes' principal directions: variance = each by how much of the
          takes' energy it carries, the median one by softening (the model's compliance plus the takes'
          covariance); normalized = the same with every take scaled to the same energy first, so a take of small
          motion counts as much as a large one; uniform = every direction of their span by softening
        enum: [normalized, variance, uniform]
        default: normalized
      softening_mirrored:
        description: >-
          soften along the takes' mirror images through the face's mid-plane too (normal to thickness.up x
          thickness.front, refined to the neutral's own symmetry): a one-sided take teaches the model its other side
        type: boolean
        default: false
      softening_subspace_modes:
        description: >-
          natural modes the softened model is solved among (with the takes' span; null = 3 x n_modes)
        type: [integer, "null"]
        minimum: 1
        maximum: 15000
        default: null
      softening_directions:
        description: >-
          the model is softened along at most this many principal directions of the takes (the largest; a
          population's many takes: their number then bounds neither time nor memory); null: along all of them
        type: [integer, "null"]
        minimum: 1
        maximum: 5000
        default: 500
      fit:
        description: choose the model (thickness, the mouth region's thickness and stiffness, border) per actor from its takes first (facemodes fit-model)
        type: boolean
        default: false
      mass:
        description: lumped (diagonal) or consistent (linear-interpolation) mass; see docs/modal-basis.md
        enum: [lumped, consistent]
        default: lumped
      rotary_inertia:
        description: >-
          rho h^3 / 12 on the rotations too (Mindlin); off, as Kirchhoff's theory has it: on, the drilling penalty
          gives spurious modes of almost pure rotation (docs/modal-basis.md)
        type: boolean
        default: false
      drilling_factor:
        description: drilling penalty as a fraction of G * thickness
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.01
      calculix_element:
        description: >-
          CalculiX shell element: S6 (midside nodes added; ccx expands it into a solid, accurate where that holds),
          S3 (expanded too, far too stiff in bending), US3 (ccx's unexpanded shell: never folds, but a Mindlin
          plate, so a thick shell's frequencies come out lower), or auto (S6 where its expansion holds; a deck takes
          US3 where S6 would fold, a calculix solve is then refused and the auto solver takes scipy)
        enum: [auto, S6, S3, US3]
        default: auto
  material:
    description: >-
      soft-tissue-like by default (Young's modulus 0.1 MPa, 1100 kg/m^3); in mm, MPa and t/mm^3 the frequencies
      come out in Hz. E and rho scale every frequency alike and leave the mode shapes as they are; nu changes them
    type: object
    additionalProperties: false
    default: {}
    properties:
      E_mpa: {type: number, exclusiveMinimum: 0, default: 0.1}
      nu: {type: number, exclusiveMinimum: -1, exclusiveMaximum: 0.5, default: 0.3}
      rho_t_per_mm3: {type: number, exclusiveMinimum: 0, default: 1.1e-9}
      regions:
        description: >-
          stiffness regions: spheres where Young's modulus is multiplied by stiffness_factor (the mass stays),
          applied in order over the rest, each blended over its transition_mm; placed as thickness.regions are
          (center in the mesh's frame, or below_nose_tip_mm along thickness.up and behind_nose_tip_mm along
          -thickness.front)
        type: array
        default: []
        items:
          type: object
          additionalProperties: false
          required: [stiffness_factor, radius_mm]
          properties:
            stiffness_factor: {type: number, exclusiveMinimum: 0, maximum: 1000}
            radius_mm: {type: number, exclusiveMinimum: 0}
            transition_mm: {type: number, minimum: 0, default: 0.0}
            center: {type: ["array", "null"], items: {type: number}, minItems: 3, maxItems: 3, default: null}
            below_nose_tip_mm: {type: number, default: 0.0}
            behind_nose_tip_mm: {type: number, default: 0.0}
      stiffness_map:
        description: >-
          a factor on Young's modulus per triangle of one actor's FE surface, over the regions' (the mass stays):
          facemodes fit-model writes it when it codes the actor's held-out expressions better; steps are the
          factor's log10 times steps_per_decade, one signed byte per triangle, base64; mesh_sha256 names the
          surface it belongs to (null: none)
        type: ["object", "null"]
        default: null
        additionalProperties: false
        required: [mesh_sha256, steps_per_decade, steps]
        properties:
          mesh_sha256: {type: string, pattern: "^[0-9a-f]{64}$"}
          steps_per_decade: {type: integer, minimum: 1, maximum: 100}
          steps: {type: string}
          exponent: {type: number, minimum: 0, description: the fit's exponent (a record; the steps are the map)}
  thickness:
    type: object
    additionalProperties: false
    default: {}
    properties:
      default_mm:
        description: >-
          the shell's thickness, mm; the default (with the soft mouth region below) is the model fitted to real
          expression shapes (docs/modal-basis.md): thick, so that membrane and bending modes come together
        type: number
        exclusiveMinimum: 0
        maximum: 500
        default: 50.0
      upper_mm:
        description: thickness of the upper face (null for none); package 0.2's default model had 1 mm and 3 mm here
        type: [number, "null"]
        exclusiveMinimum: 0
        maximum: 500
        default: null
      above_nose_tip_mm:
        description: the upper face starts this far above the nose tip, along `up`
        type: number
        default: 5.0
      up:
        description: >-
          the face's up direction in the mesh's frame; null: found from the face (facemodes.surface.face_frame: its
          longest extent across front, the side where it is wider, rounded to the nearest axis)
        type: [array, "null"]
        items: {type: number}
        nonzero: true
        minItems: 3
        maxItems: 3
        default: null
      front:
        description: >-
          the direction the face looks at, in the mesh's frame (the nose tip is furthest along it); null: found from
          the face (its mean normal, the way it bulges, rounded to the nearest axis)
        type: [array, "null"]
        items: {type: number}
        nonzero: true
        minItems: 3
        maxItems: 3
        default: null
      plane:
        description: instead of the nose-tip rule, faces whose centroid is on the normal's side of this plane are upper
        type: ["object", "null"]
        additionalProperties: false
        required: [point, normal]
        properties:
          point: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
          normal: {type: array, items: {type: number}, minItems: 3, maxItems: 3, nonzero: true}
        default: null
      transition_mm:
        description: width of a smooth (cosine) change between default_mm and upper_mm, mm (0 = a step)
        type: number
        minimum: 0
        default: 0.0
      regions:
        description: >-
          spheres of their own thickness, applied in order over the rest, each blended over its transition_mm;
          centre given in the mesh's frame (center) or relative to the nose tip (below_nose_tip_mm along up,
          behind_nose_tip_mm along -front)
        type: array
        default:
          - {thickness_mm: 25.0, radius_mm: 45.0, transition_mm: 30.0, below_nose_tip_mm: 30.0, behind_nose_tip_mm: 0.0}
        items:
          type: object
          additionalProperties: false
          required: [thickness_mm, radius_mm]
          properties:
            thickness_mm: {type: number, exclusiveMinimum: 0, maximum: 500}
            radius_mm: {type: number, exclusiveMinimum: 0}
            transition_mm: {type: number, minimum: 0, default: 0.0}
            center: {type: ["array", "null"], items: {type: number}, minItems: 3, maxItems: 3, default: null}
            below_nose_tip_mm: {type: number, default: 0.0}
            behind_nose_tip_mm: {type: number, default: 0.0}
  dataset:
    description: >
      a capture session on disk (layout in docs/measurement-files.md: calibration/, actors/ACTOR/neutral/,
      actors/ACTOR/EXPRESSION/TAKE/); null = the embedded phantom, made by the workflow
    type: ["string", "null"]
    default: null
  takes:
    description: >
      an optional sample sheet (TSV: actor, expression, take, left, right), instead of finding the takes from the
      dataset's layout; relative paths are relative to the workflow's directory
    type: ["string", "null"]
    default: null
  calibrate:
    description: the stereo rig's calibration (facemodes calibrate)
    type: object
    additionalProperties: false
    default: {}
    properties:
      backend:
        description: >
          opencv (calibrateCamera + stereoCalibrate), mrcal (mrcal-calibrate-cameras, LENSMODEL_OPENCV8, with its
          outlier rejection and projection uncertainty; Debian's mrcal), or auto (mrcal when installed)
        enum: [opencv, mrcal, auto]
        default: opencv
  measure:
    description: the stereo measurement (facemodes reconstruct and track)
    type: object
    additionalProperties: false
    default: {}
    properties:
      fps:
        description: >-
          the frame rate of the dataset's sequence takes (folders of frames), frames/s; the embedded phantom's is
          phantom.fps
        type: number
        exclusiveMinimum: 0
        maximum: 10000
        default: 25.0
      step_px:
        description: spacing of the measured points on the rectified left image, px
        type: integer
        minimum: 1
        maximum: 64
        default: 4
      subset_radius_px:
        description: half-size of the correlation subsets, px (a subset is 2 r + 1 px wide)
        type: integer
        minimum: 3
        maximum: 50
        default: 8
      zncc_min:
        description: points whose correlation (ZNCC) is below this are masked, not kept
        type: number
        minimum: 0
        maximum: 1
        default: 0.9
      near_mm:
        description: the working volume's near end, mm from the rig; the disparity search covers near_mm..far_mm
        type: number
        exclusiveMinimum: 0
        default: 300.0
      far_mm:
        description: the working volume's far end, mm (a face 400-1,000 mm away, plus its own depth)
        type: number
        exclusiveMinimum: 0
        default: 1200.0
      min_coverage:
        description: >-
          the least fraction of the face region (docs/measurement-files.md) the neutral must measure; under it,
          reconstruct fails and names the cause it sees (0 = never)
        type: number
        minimum: 0
        maximum: 1
        default: 0.5
  repair:
    description: the FE surface made from the measured neutral (facemodes repair) and the transfer of takes onto it
    type: object
    additionalProperties: false
    default: {}
    properties:
      target_nodes:
        description: node count of the FE surface (reached within about 2 %)
        type: integer
        minimum: 100
        maximum: 200000
        default: 3000
      max_hole_fraction:
        description: holes whose border is shorter than this fraction of the outer border are filled (1, the default, fills every hole but the outer border)
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 1.0
      crop_radius_mm:
        description: keep only the surface within this distance of its centroid, mm (null = no crop)
        type: ["number", "null"]
        exclusiveMinimum: 0
        default: null
      max_distance_mm:
        description: a FE node further than this from the measured surface gets no measured displacement, mm
        type: number
        exclusiveMinimum: 0
        default: 0.5
  registration:
    description: >-
      the population route (docs/population.md): a template face registered onto every actor's FE surface
      (facemodes register), their takes carried onto it, and one modal basis for them all
    type: object
    additionalProperties: false
    default: {}
    properties:
      population:
        description: >-
          code every actor on one face (the population route) besides each on its own; null (the default): when
          there are two actors or more
        type: ["boolean", "null"]
        default: null
      template:
        description: >-
          a template of one's own (an open triangle surface of a face in mm, any mesh format meshio reads; relative
          to the run's directory), remeshed to repair.target_nodes as the default is; null (the default): the face
          model's generic neutral
        type: ["string", "null"]
        default: null
      shape_modes:
        description: >-
          the default template's face-model identity modes fitted before the non-rigid registration (0: none;
          a template of one's own has none)
        type: integer
        minimum: 0
        maximum: 30
        default: 30
      max_distance_mm:
        description: a registered template node further than this from the actor's surface lies past its border, mm
        type: number
        exclusiveMinimum: 0
        default: 2.0
  fit:
    description: >-
      fit-model's search for an actor's shell model (facemodes fit-model, and the workflow's fit_model rule when
      modes.fit is true; docs/modal-basis.md)
    type: object
    additionalProperties: false
    default: {}
    properties:
      k:
        description: >-
          the coordinate counts whose mean coding error the fit minimises; those above modes.n_modes are left out
          (modes.n_modes itself when none is left)
        type: array
        items: {type: integer, minimum: 1, maximum: 5000}
        minItems: 1
        default: [20, 50, 100, 200]
      boundaries:
        description: the border conditions tried, each with its own search
        type: array
        items: {enum: [clamped, pinned, mixed, free]}
        minItems: 1
        uniqueItems: true
        default: [clamped, mixed, free]
      max_evaluations:
        description: models solved per border condition (Nelder-Mead)
        type: integer
        minimum: 1
        maximum: 1000
        default: 16
      map_exponents:
        description: >-
          stiffness map exponents tried on the model found, each cross-validated by expression; the map is kept
          when it codes held-out expressions better ([]: no map)
        type: array
        items: {type: number, minimum: 0, maximum: 3}
        default: [0.3, 0.5]
      softenings:
        description: >-
          softenings along the takes (modes.softening) the basis trial tries, each with and without the mirror
          images, beside the unsoftened shell and the generic basis ([]: none)
        type: array
        items: {type: number, minimum: 0, maximum: 1}
        default: [0.9, 0.95, 0.98, 0.99, 0.995, 0.998, 0.999]
  coding:
    type: object
    additionalProperties: false
    default: {}
    properties:
      tikhonov:
        description: Tikhonov weight of the projection (relative to the mean diagonal of the normal matrix); 0 = plain least squares
        type: number
        minimum: 0
        default: 0.0
      method:
        description: least-squares on the valid nodes (default) or the paper's inner product V^T M Q_i
        enum: [least-squares, inner]
        default: least-squares
      energy:
        description: >-
          the strain-energy weight of the projection (relative to the mean diagonal of the normal matrix, the
          modes' frequencies squared as the weights): a take's unmeasured nodes filled as the shell would bend
          there, where least squares alone lets the modes swing (the mouth of an opened jaw); 0 = plain least
          squares. python bench/sequence.py reads a sequence's frames with 0.01
        type: number
        minimum: 0
        default: 0.0
  live:
    description: reading a face live from a stereo stream (facemodes live)
    type: object
    additionalProperties: false
    default: {}
    properties:
      points:
        description: >-
          at most this many neutral points tracked per frame: the neutral's grid taken at every s-th row and
          column (s fractional, in steps of 0.05), the smallest s that leaves this many or fewer (a frame's time
          grows with its points)
        type: integer
        minimum: 10
        maximum: 10000000
        default: 1200
      n_modes:
        description: the coordinates coded and published per frame, the basis's first ones; 0 = every mode
        type: integer
        minimum: 0
        maximum: 5000
        default: 50
      sparse_subsets:
        description: >-
          each subset matched on half its pixels, a checkerboard's (as wide): a live frame's correlation costs
          about its pixels; a match is less accurate (docs/live.md)
        type: boolean
        default: true
  report:
    description: the figures of the Snakemake report
    type: object
    additionalProperties: false
    default: {}
    properties:
      coordinate_modes:
        description: how many modes the coordinates figure (figures/coordinates.png) shows; null = all of them
        type: ["integer", "null"]
        minimum: 1
        default: null
