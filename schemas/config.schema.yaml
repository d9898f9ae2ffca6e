# The workflow's config schema. The stage sections (ingest .. evaluate) are generated from the
# settings dataclasses by `python -m wildsmoke.schema`: edit those, not these sections.
$schema: https://json-schema.org/draft/2020-12/schema
description: 'wildsmoke configuration. `scenes` says what each clip is (inputs only, DESIGN.md); the stage sections say what the method
  does. Cores and memory belong on the command line.

  '
type: object
additionalProperties: false
required: [scenes]
properties:
  scenes:
    type: object
    description: scenes keyed by name; the name is the {scene} wildcard
    propertyNames: {pattern: '^[A-Za-z0-9_-]+$'}
    minProperties: 1
    additionalProperties: {$ref: '#/$defs/scene'}
  suite:
    type: object
    default: {}
    description: 'the scene suite (bench/suite.yaml): synthetic scenes by name, made by rule synthesize and added to `scenes`'
    propertyNames: {pattern: '^[A-Za-z0-9_-]+$'}
    additionalProperties: {$ref: '#/$defs/synthetic'}
  gpus: {type: integer, minimum: 0, maximum: 16, default: 0, description: 'GPUs each job of a stage that can use CUDA (dehaze, physical,
      visual, simulate) asks the executor for, as resource `gpu` (profiles/slurm); 0 where there are none. A job uses CUDA when it finds
      it, whatever this says'}
  tradeoff:
    type: object
    default: {}
    additionalProperties: false
    description: 'the accuracy-time trade-off (bench/tradeoff.yaml, rule tradeoff): every point a copy of every base scene, named BASE-POINT,
      run with its own preset and settings'
    properties:
      scenes:
        type: array
        items: {type: string}
        uniqueItems: true
        default: []
        description: base scenes, of `scenes` or `suite`; each is its own point `default`
      points:
        type: object
        default: {}
        propertyNames:
          pattern: ^[A-Za-z0-9_]+$
          not: {const: default}
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            preset: {$ref: '#/$defs/preset'}
            settings: {$ref: '#/$defs/scene_settings'}
  ingest:
    type: object
    additionalProperties: false
    default: {}
    description: 'The clip: generated from wildsmoke.io.video.IngestConfig'
    properties:
      max_size: {type: integer, minimum: 16, maximum: 4096, default: 512, description: 'long side of the working size (never upscaled)
          [px]'}
      folder_fps: {type: number, exclusiveMinimum: 0.0, default: 24.0, description: 'frame rate of a frame folder (a video file carries
          its own) [1/s]'}
  annotate:
    type: object
    additionalProperties: false
    default: {}
    description: 'Box prompt: generated from wildsmoke.clean.annotate.AnnotateConfig'
    properties:
      grabcut_iterations: {type: integer, minimum: 1, maximum: 50, default: 5, description: GrabCut iterations for a box prompt}
  geometry:
    type: object
    additionalProperties: false
    default: {}
    description: 'DUSt3R geometry import (paper 3.2): generated from wildsmoke.cameras.pointmaps.GeometryConfig'
    properties:
      conf_threshold: {type: number, minimum: 1.0, default: 2.0, description: a pointmap pixel is measured where DUSt3R's raw confidence
          is above this}
  masks:
    type: object
    additionalProperties: false
    default: {}
    description: 'Mask propagation (paper 3.1): generated from wildsmoke.clean.masks.propagate.MaskConfig'
    properties:
      smoothing_sigma: {type: number, minimum: 0.0, maximum: 50.0, default: 1.5, description: 'f_g Gaussian sigma, pixels of the frames
          given (0 = off)'}
      max_side_px: {type: integer, minimum: 64, maximum: 4096, default: 256, description: 'longer side of the processing grid; larger
          frames are downscaled [px]'}
      max_step_px: {type: number, minimum: 1.0, maximum: 32.0, default: 4.0, description: 'largest boundary motion per frame [px]'}
      label_band_px: {type: number, minimum: 0.0, maximum: 16.0, default: 0.0, description: 'pixels this close to a mask boundary are
          never training labels [px]'}
      evidence_deadzone: {type: number, minimum: 0.0, maximum: 6.0, default: 1.0, description: '|log-likelihood ratio| below this is
          ignored'}
      evidence_clip: {type: number, minimum: 1.0, maximum: 20.0, default: 6.0, description: log-likelihood ratios are clipped to +-this}
      evidence_sigma_px: {type: number, minimum: 0.0, maximum: 8.0, default: 1.0, description: 'Gaussian smoothing of the evidence map
          [px]'}
      state_clip: {type: number, minimum: 0.5, maximum: 20.0, default: 1.5, description: 'per-pixel log-odds state is clipped to +-this:
          the inertia of the mask'}
      state_decay: {type: number, minimum: 0.0, maximum: 1.0, default: 0.8, description: per-frame factor pulling the state towards
          state_rest (0..1; 1 = no decay)}
      state_rest: {type: number, minimum: -10.0, maximum: 0.0, default: -1.0, description: log-odds the state decays to without evidence}
      label_confidence: {type: number, minimum: 0.0, maximum: 1.0, default: 0.8, description: '|state| / state_clip a pixel needs to
          become a training label'}
      anchor_fraction: {type: number, minimum: 0.0, maximum: 0.95, default: 0.8, description: share of reference-frame samples in each
          update's training set}
      memory_fraction: {type: number, minimum: 0.0, maximum: 4.0, default: 1.0, description: 'memory samples per update, relative to
          the newest frame''s'}
      samples_per_frame: {type: integer, minimum: 500, maximum: 100000, default: 8000, description: training pixels drawn per frame}
      memory_samples_per_frame: {type: integer, minimum: 0, maximum: 100000, default: 2000, description: 'of those, kept in the memory
          of earlier frames'}
      hidden_units: {type: integer, minimum: 4, maximum: 256, default: 32, description: width of the two hidden layers of the MLP}
      initial_steps: {type: integer, minimum: 10, maximum: 5000, default: 300, description: Adam steps on the reference frame}
      update_steps: {type: integer, minimum: 0, maximum: 1000, default: 30, description: Adam steps per frame during the first pass}
      refine_passes: {type: integer, minimum: 0, maximum: 5, default: 1, description: refinement passes with a classifier learned from
          all frames}
      refine_samples_per_frame: {type: integer, minimum: 100, maximum: 100000, default: 2000, description: training pixels per frame
          for the refinement classifier}
      refine_anchor_fraction: {type: number, minimum: 0.0, maximum: 0.95, default: 0.2, description: share of reference samples in the
          refinement training set}
      refine_steps: {type: integer, minimum: 10, maximum: 10000, default: 600, description: Adam steps of the refinement classifier}
      batch_size: {type: integer, minimum: 64, maximum: 65536, default: 2048, description: pixels per Adam step}
      learning_rate: {type: number, minimum: 1.0e-05, maximum: 1.0, default: 0.01, description: Adam learning rate}
      weight_decay: {type: number, minimum: 0.0, maximum: 1.0, default: 0.0001, description: Adam L2 weight decay}
      flow_background_sigma_px: {type: number, minimum: 1.0, maximum: 100.0, default: 12.0, description: 'reach of the background-flow
          interpolation into the mask [px]'}
      flow_exclusion_px: {type: integer, minimum: 0, maximum: 50, default: 5, description: 'dilation of the previous mask excluded from
          the background flow [px]'}
      seed: {type: integer, minimum: 0, maximum: 2147483647, default: 0, description: seed of weight initialisation and sampling}
      visibility_threshold: {type: number, minimum: 0.0, maximum: 1.0, default: 0.4, description: 'smoke_visibility below this is "dense",
          else "light"'}
      visibility_core_fraction: {type: number, minimum: 0.0, maximum: 0.95, default: 0.5, description: deepest share of the mask used
          as the smoke core}
      visibility_ring_px: {type: integer, minimum: 2, maximum: 64, default: 8, description: 'width of the background ring around the
          mask [px]'}
      complete_reach_px: {type: integer, minimum: 0, maximum: 32, default: 4, description: 'completion: farthest a pixel may lie from
          a mask to join it, px of the frames (0 = off) [px]'}
      complete_opacity: {type: number, minimum: 0.0, maximum: 1.0, default: 0.08, description: 'completion: least smoothed opacity against
          the revealed background'}
      complete_sigma_px: {type: number, minimum: 0.0, maximum: 8.0, default: 1.0, description: 'completion: Gaussian smoothing of that
          opacity, px [px]'}
      complete_window: {type: integer, minimum: 1, maximum: 10000, default: 32, description: 'completion: frames each way searched for
          the background'}
      change_gain: {type: number, minimum: 0.0, maximum: 20.0, default: 0.0, description: 'change evidence: log-odds per unit log of
          change over the background''s own (0 = off)'}
      change_ratio: {type: number, minimum: 1.0, maximum: 100.0, default: 3.0, description: 'change evidence: change over the background''s
          own level that counts as neutral'}
      change_sigma_px: {type: number, minimum: 0.0, maximum: 8.0, default: 1.0, description: 'change evidence: Gaussian smoothing of
          the colour difference, px [px]'}
  cameras:
    type: object
    additionalProperties: false
    default: {}
    description: 'Cameras and initial points (paper 3.2): generated from wildsmoke.config.CameraBackend, wildsmoke.cameras.model.CameraConfig'
    properties:
      backend:
        type: string
        enum: [auto, dust3r, transforms, builtin]
        default: auto
        description: 'auto: dust3r if the scene has it, else transforms, else builtin'
      min_points: {type: integer, minimum: 1, default: 100, description: fewest initial smoke points}
      max_points: {type: integer, maximum: 100000, default: 300, description: most initial smoke points}
      target_points: {type: integer, minimum: 1, default: 200, description: what the voxel-size bisection aims for}
      mask_threshold: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.5, description: a mask value above this is
          smoke}
      point_frames: {type: integer, minimum: 0, default: 1, description: 'points describe the first n frames (frame 0, the reference
          mask''s, by default); 0 = all'}
      min_occupancy: {type: number, minimum: 0, maximum: 1, default: 0.5, description: downsampling drops voxels with fewer points than
          this x the median voxel count}
      outlier_factor: {type: number, minimum: 1, default: 3.0, description: drop points farther than this x the 90th-percentile distance
          from the median point}
      consistency_vote: {type: number, minimum: 0, maximum: 1, default: 0.9, description: keep a point inside the (dilated) masks in
          this share of the frames that see it; 0 = off}
      consistency_dilate: {type: number, minimum: 0, maximum: 0.5, default: 0.0, description: 'mask dilation for that check, fraction
          of max(W,H)'}
      level_world: {type: boolean, default: true, description: level "up" from the cameras' x axes (wildsmoke/cameras/model.py)}
      seed: {type: integer, minimum: 0, default: 0, description: 'random generator seed (subsampling, jitter)'}
      conf_steps: {type: integer, minimum: 0, maximum: 20, default: 6, description: 'fallback: halve (geometry.conf_threshold - 1) this
          many times'}
      frame_points: {type: integer, minimum: 0, maximum: 100000, default: 400, description: most surface points kept per frame (random
          subset); 0 = none}
      single_view_depth: {type: number, minimum: 0, default: 0.0, description: smoke depth (source world units) when one view cannot
          triangulate it; 0 = automatic}
      max_keyframes: {type: integer, minimum: 3, default: 64, description: frames used for structure from motion (evenly spaced)}
      feature_size: {type: integer, minimum: 64, maximum: 4096, default: 256, description: long side (px) frames are upscaled to for
          SIFT}
      sift_features: {type: integer, minimum: 50, maximum: 20000, default: 1500, description: SIFT features per keyframe}
      sift_contrast: {type: number, maximum: 0.1, exclusiveMinimum: 0, default: 0.02, description: SIFT contrast threshold (COLMAP's
          peak threshold x 3)}
      mask_dilate: {type: number, minimum: 0, maximum: 0.5, default: 0.03, description: 'smoke mask dilation before detection, fraction
          of max(W,H)'}
      border: {type: number, minimum: 0.0, maximum: 0.5, default: 0.02, description: 'keypoints nearer the image border are dropped,
          fraction of max(W,H)'}
      ratio_test: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.8, description: Lowe's ratio}
      colmap_runs: {type: integer, minimum: 1, maximum: 50, default: 5, description: 'COLMAP mappings (seeds seed, seed+1, ..): the
          median-focal model is kept'}
      focal_prior: {type: number, exclusiveMinimum: 0, default: 1.2, description: 'focal the adjustment starts from, x max(W,H) (COLMAP''s
          default)'}
      focal_min: {type: number, exclusiveMinimum: 0, default: 0.5, description: 'smallest focal accepted or tried by the fallback, x
          max(W,H)'}
      focal_max: {type: number, exclusiveMinimum: 0.0, default: 3.0, description: 'largest focal accepted or tried by the fallback,
          x max(W,H), > focal_min'}
      ransac_px: {type: number, exclusiveMinimum: 0, default: 1.0, description: 'fallback: homography RANSAC threshold, px of the working
          size [px]'}
      min_matches: {type: integer, minimum: 8, default: 15, description: 'fallback: fewest matches for a keyframe step''s homography'}
      fallback_focal: {type: number, exclusiveMinimum: 0.0, default: 1.2, description: 'focal when it cannot be observed (static camera),
          x max(W,H)'}
      axis_views: {type: integer, minimum: 2, default: 32, description: most views used to triangulate the smoke's axis (evenly spaced)}
      silhouette_shrink: {type: number, maximum: 1, exclusiveMinimum: 0, default: 0.5, description: fill only this inner fraction of
          each silhouette chord}
      strict: {type: boolean, default: false, description: 'builtin: raise ValueError on degenerate motion instead of the fallback'}
      stereo_size: {type: integer, minimum: 0, default: 128, description: 'builtin: long side the plane sweep runs at (its depth upsampled
          to the working size); 0 = no sweep [px]'}
  views:
    type: object
    additionalProperties: false
    default: {}
    description: 'Generated views (paper 3.3): generated from wildsmoke.views.schedule.ViewsConfig'
    properties:
      generator:
        type: string
        enum: [auto, prior, builtin, sv4d]
        default: auto
        description: 'where the views come from (auto: sv4d if the scene has clips, else builtin)'
      prior_weights:
        type: [string, 'null']
        default: null
        description: 'the view prior''s weights (rule prior_model''s view_prior.pt); null: the shipped ones'
      offsets:
        type: array
        items: {type: number, minimum: -180, maximum: 180}
        minItems: 1
        default: [-30.0, -20.0, -10.0, 10.0, 20.0, 30.0]
        description: azimuth offsets of the generated views, each in [-180, 180]
      elevation_deg: {type: number, minimum: -90, maximum: 90, default: 0.0, description: 'pitch offset of every view [deg]'}
      clip_length: {type: integer, minimum: 2, default: 21, description: 'frames per generated clip (SV4D 2.0: 21)'}
      decay: {type: number, minimum: 0, default: 0.02, description: 'k: a frame''s generated-view weight is w_min + (1 - w_min) exp(-k
          (t - t0)) (App. A.5)'}
      min_weight: {type: number, minimum: 0, maximum: 1, default: 0.0, description: 'w_min, the floor of that weight'}
      silhouette_alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.01, description: opacity above which a (blurred)
          pixel is inside the silhouette}
      silhouette_blur: {type: number, minimum: 0, default: 1.0, description: Gaussian sigma applied to alpha before thresholding}
      depth_spread: {type: number, minimum: 0, default: 0.5, description: half-range of a cross-section centre's depth / its half-width}
      sample_spacing: {type: number, maximum: 4, exclusiveMinimum: 0, default: 2.0, description: target-image spacing of the depth hypotheses}
      max_samples: {type: integer, minimum: 1, default: 8, description: depth hypotheses per view at most}
      depth_radius: {type: number, exclusiveMinimum: 0, default: 0.05, description: 'Gaussian radius of the point-depth interpolation
          where a frame has its own points, x max(H, W)'}
      initial_depth_radius: {type: number, exclusiveMinimum: 0.0, default: 0.1, description: 'the same radius where the depths come
          from the initial points, x max(H, W)'}
      depth_prior: {type: number, exclusiveMinimum: 0, default: 1.0, description: weight of the centre's depth against the points (sum
          of Gaussian weights)}
  dehaze:
    type: object
    additionalProperties: false
    default: {}
    description: 'Dehazing fine-tuning (paper 3.1): generated from wildsmoke.config.DehazeWeights, wildsmoke.clean.dehaze.fine_tuning.DehazeConfig'
    properties:
      weights:
        type: [string, 'null']
        default: null
        description: 'official DehazeFormer-T checkpoint to start from (docs/errors.md); null: from scratch'
      dark_patch: {type: integer, minimum: 1, maximum: 63, default: 5, description: 'min-filter size of the dark channel [px]'}
      dark_top_fraction: {type: number, minimum: 1.0e-05, maximum: 0.1, default: 0.001, description: 'fraction of in-mask pixels: brightest
          dark-channel pixels averaged into A'}
      dcp_omega: {type: number, minimum: 0, maximum: 1, default: 0.95, description: 'He''s haze-keeping factor, S~ = omega * dark(I
          / A) inside the masks'}
      coarse_blur_px: {type: number, minimum: 0, maximum: 16, default: 1.5, description: 'Gaussian sigma that smooths S~ (the prior''s
          patch blockiness) [px]'}
      opacity_gain_min: {type: number, minimum: 0, maximum: 4, default: 0.6, description: lowest random gain on a pasted S~}
      opacity_gain_max: {type: number, minimum: 0, maximum: 4, default: 1.4, description: highest random gain on a pasted S~}
      max_opacity: {type: number, minimum: 0, maximum: 0.99, default: 0.95, description: S~ is clipped here (the background must stay
          visible)}
      scale_min: {type: number, minimum: 0.25, maximum: 4, default: 0.8, description: lowest random zoom of a pasted S~}
      scale_max: {type: number, minimum: 0.25, maximum: 4, default: 1.25, description: highest random zoom of a pasted S~}
      smoke_shading: {type: number, minimum: 0, maximum: 0.5, default: 0.1, description: relative amplitude of smooth smoke-colour variation
          (self-shadowing)}
      clean_margin_px: {type: integer, minimum: 0, maximum: 32, default: 3, description: 'masks grow by this before their complement
          counts as smoke-free [px]'}
      smokes_per_crop: {type: integer, minimum: 1, maximum: 8, default: 2, description: coarse-opacity crops composited (over each other)
          per training crop}
      min_clean_fraction: {type: number, minimum: 0, maximum: 1, default: 0.25, description: a training crop needs at least this share
          of smoke-free pixels}
      iterations: {type: integer, minimum: 0, maximum: 100000, default: 300, description: optimiser steps}
      batch: {type: integer, minimum: 1, maximum: 256, default: 4, description: crops per step}
      crop: {type: integer, minimum: 8, maximum: 1024, default: 64, description: 'training crop side (smaller frames use the whole frame)
          [px]'}
      lr: {type: number, minimum: 1.0e-06, maximum: 0.1, default: 0.004, description: AdamW peak learning rate}
      weight_decay: {type: number, minimum: 0, maximum: 1, default: 0.01, description: AdamW decoupled weight decay}
      grad_clip: {type: number, minimum: 0.001, maximum: 1000.0, default: 1.0, description: gradient norm clip (guards the high learning
          rate)}
      warmup: {type: integer, minimum: 0, maximum: 10000, default: 20, description: steps of linear learning-rate warm-up (cosine decay
          after)}
      seed: {type: integer, minimum: 0, maximum: 2147483647, default: 0, description: seeds the crop/smoke sampling}
      inference_batch: {type: integer, minimum: 1, maximum: 256, default: 4, description: frames per forward pass}
      flip_average: {type: boolean, default: true, description: average the network on the frame and its mirror image (2x inference
          cost)}
      reveal_window: {type: integer, minimum: 0, maximum: 10000, default: 32, description: 'frames each way searched for the background
          motion reveals (0 = network only) [frames]'}
      reveal_align_px: {type: number, minimum: 0, maximum: 16, default: 3.0, description: 'largest shift re-registering the revealed
          background to each frame (0 = off) [px]'}
      reveal_weight: {type: number, minimum: 0, maximum: 1, default: 0.8, description: the flow-revealed background's share in the blend
          with the network's}
      reveal_method:
        type: string
        enum: [depth, flow]
        default: depth
        description: 'background behind the smoke: by the cameras'' depth where measured, the rest by flow; or all by flow'
      depth_reveal_weight: {type: number, minimum: 0, maximum: 1, default: 1.0, description: the depth-revealed background's share in
          the blend with the network's}
  extract:
    type: object
    additionalProperties: false
    default: {}
    description: 'Clean-smoke extraction (paper 3.1): generated from wildsmoke.clean.extract.ExtractConfig'
    properties:
      colour_prior: {type: number, minimum: 0, maximum: 1000, default: 1.0, description: 'weight of (m - a S)^2: how far the smoke''s
          grey may stray from a (large: the paper''s inversion)'}
      smoke_grey:
        type: string
        enum: [fit, atmospheric]
        default: fit
        description: 'the grey a the prior pulls to: fitted to the video where it can be, or the atmospheric light''s'
      window_sigma_px: {type: number, minimum: 0, maximum: 16, default: 1.0, description: 'Gaussian sigma of the neighbourhood S and
          m are fitted over (0: the pixel alone) [px]'}
      dense_reveal_window: {type: integer, minimum: 0, maximum: 10000, default: 32, description: 'dense smoke: frames each way searched
          for the background behind it (0: fill from around)'}
      dense_reveal_method:
        type: string
        enum: [depth, flow]
        default: depth
        description: 'dense smoke: background behind it by the cameras'' depth where they carry one, the rest by flow'
      dense_clean_margin_px: {type: integer, minimum: 0, maximum: 32, default: 3, description: 'dense smoke: px the masks grow by before
          their complement counts as smoke-free background [px]'}
  physical:
    type: object
    additionalProperties: false
    default: {}
    description: 'Physical particles (paper 3.4): generated from wildsmoke.particles.physical.PhysicalConfig'
    properties:
      copies_per_point: {type: integer, minimum: 1, maximum: 64, default: 4, description: physical particles seeded around each initial
          point}
      init_spread: {type: number, exclusiveMinimum: 0.0, default: 0.5, description: 'std-dev of the seeding jitter, in mean point spacings'}
      render_scale: {type: number, exclusiveMinimum: 0.0, default: 0.7, description: 'isotropic render std-dev, in mean point spacings'}
      init_opacity: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.2, description: initial opacity of a particle's
          Gaussian}
      first_frame_iterations: {type: integer, minimum: 1, default: 200, description: Adam steps on frame 0}
      iterations_per_frame: {type: integer, minimum: 0, default: 20, description: Adam steps on each later training frame}
      first_position_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.002, description: 'Adam learning rate of the
          positions on frame 0, world units per step'}
      position_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.001, description: 'Adam learning rate of the correction
          to the PBF prediction, world units per step'}
      color_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.0025, description: Adam learning rate of the particles'
          colour (logit units)}
      opacity_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.05, description: Adam learning rate of the particles'
          opacity (logit units)}
      buoyancy_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.05, description: Adam learning rate of the unconstrained
          buoyancy parameter}
      buoyancy_init: {type: number, exclusiveMinimum: 0.0, exclusiveMaximum: 1.0, default: 0.5, description: 'initial buoyancy, as a
          fraction of [buoyancy_min, buoyancy_max]'}
      density_weight: {type: number, minimum: 0.0, default: 1.0, description: weight of the PBF density-constraint loss}
      alpha_weight: {type: number, minimum: 0.0, default: 0.2, description: L1 on opacity beside the photometric term}
      view_weight: {type: number, minimum: 0.0, default: 1.0, description: multiplies the generated views' weights w_t (the input frame
          weighs 1)}
      max_side_px: {type: integer, minimum: 16, maximum: 4096, default: 128, description: 'long side the particles are fitted at; larger
          frames are area-averaged down [px]'}
      seed: {type: integer, minimum: 0, default: 0, description: seeds the particles' initial jitter}
      pbf:
        type: object
        additionalProperties: false
        default: {}
        description: 'Position-based fluids: generated from wildsmoke.particles.pbf.solver.PBFConfig'
        properties:
          kernel_radius: {type: number, exclusiveMinimum: 0.0, default: 2.0, description: h of the poly6 / spiky kernels and of the
              neighbour search (FluidNexus H)}
          rest_density: {type: number, exclusiveMinimum: 0.0, default: 1.5, description: rho0 for unit particle masses (FluidNexus p0)}
          relaxation: {type: number, exclusiveMinimum: 0.0, default: 0.01, description: constraint-force mixing epsilon added to the
              lambda denominator}
          solver_iterations: {type: integer, minimum: 0, default: 10, description: density-constraint iterations per step}
          dt: {type: number, exclusiveMinimum: 0.0, default: 0.033, description: 'time per step (one video frame at 30 fps) [s]'}
          max_neighbours: {type: integer, minimum: 1, default: 100, description: 'neighbour-list length, the particle itself included
              (FluidNexus KNN_K)'}
          scorr_k: {type: number, minimum: 0.0, default: 0.2, description: 'artificial pressure -k (W(r) / W(dq h))^n: k'}
          scorr_n: {type: integer, minimum: 1, default: 4, description: 'artificial pressure: the exponent n'}
          scorr_dq: {type: number, exclusiveMinimum: 0.0, exclusiveMaximum: 1.0, default: 0.25, description: 'artificial pressure: dq,
              a fraction of h'}
          gas_drag: {type: number, minimum: 0.0, default: 3.0, description: 'drag -k v (1 - rho/rho0) added per solver iteration (FluidNexus
              k) [1/s]'}
          constraint_averaging: {type: boolean, default: true, description: 'divide each position correction by the neighbour count
              (FluidNexus); false: textbook PBF'}
          unilateral: {type: boolean, default: false, description: enforce only rho <= rho0 (free-surface PBF); FluidNexus's gas constraint
              is bilateral}
          gravity: {type: number, minimum: 0.0, default: 9.8, description: '|g|, only the unit of FluidNexus''s alpha: buoyancy = -alpha
              g (no gravity acts on the gas) [PBF units/s^2]'}
          buoyancy_min: {type: number, minimum: 0.0, default: 0.0, description: 'lowest learnable buoyancy, an upward acceleration [PBF
              units/s^2]'}
          buoyancy_max: {type: number, minimum: 0.0, default: 14.700000000000001, description: 'highest learnable buoyancy (1.5 g: FluidNexus''s
              alpha down to -1.5) [PBF units/s^2]'}
  visual:
    type: object
    additionalProperties: false
    default: {}
    description: 'Visual particles (paper 3.4): generated from wildsmoke.particles.visual.VisualConfig'
    properties:
      copies_per_point: {type: integer, minimum: 1, maximum: 64, default: 8, description: Gaussians seeded around each initial point}
      init_spread: {type: number, exclusiveMinimum: 0.0, default: 0.5, description: 'std-dev of the seeding jitter, in mean point spacings'}
      init_scale: {type: number, exclusiveMinimum: 0.0, default: 0.5, description: 'initial std-dev of each Gaussian, in mean point
          spacings'}
      init_opacity: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.1, description: initial opacity}
      first_frame_iterations: {type: integer, minimum: 1, default: 300, description: Adam steps on frame 0}
      iterations_per_frame: {type: integer, minimum: 0, default: 40, description: Adam steps on each later training frame}
      first_position_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.002, description: 'Adam learning rate of the
          positions on frame 0, world units per step'}
      position_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.0002, description: 'Adam learning rate of the position
          refinement after advection, later frames'}
      color_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.0025, description: Adam learning rate of the Gaussians'
          colour (logit units; FluidNexus's)}
      opacity_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.05, description: Adam learning rate of the Gaussians'
          opacity (logit units)}
      scale_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.005, description: Adam learning rate of the Gaussians'
          scales (log units)}
      rotation_lr: {type: number, maximum: 1.0, exclusiveMinimum: 0.0, default: 0.001, description: Adam learning rate of the Gaussians'
          rotations (quaternion units)}
      alpha_weight: {type: number, minimum: 0.0, default: 0.2, description: L1 on opacity beside the photometric term}
      view_weight: {type: number, minimum: 0.0, default: 1.0, description: multiplies the generated views' weights w_t (the input frame
          weighs 1)}
      max_side_px: {type: integer, minimum: 16, maximum: 4096, default: 128, description: 'long side the particles are fitted at; larger
          frames are area-averaged down [px]'}
      fft_weight: {type: number, minimum: 0.0, default: 0.001, description: lambda of the FFT loss (paper)}
      fft_warmup: {type: integer, minimum: 0, default: 100, description: 'steps of linear warm-up of the FFT loss, counted over all
          frames'}
      perturb_dt_min: {type: integer, minimum: 1, default: 2, description: 'local pose perturbation: frame offset at the first frame
          (paper: 2 -> 4)'}
      perturb_dt_max: {type: integer, minimum: 0, default: 4, description: '... and at the last training frame'}
      seed: {type: integer, minimum: 0, default: 0, description: seeds the Gaussians' initial jitter}
  ablation:
    type: object
    additionalProperties: false
    default: {}
    description: 'Ablation switches (paper Table 4): generated from wildsmoke.particles.gaussians.Switches'
    properties:
      extraction: {type: boolean, default: true, description: fit the extracted smoke (false - the raw grey frames)}
      point_init: {type: boolean, default: true, description: seed particles from the initial points (false - uniform in a cube)}
      perturbation: {type: boolean, default: true, description: local pose perturbation}
      multiview: {type: boolean, default: true, description: generated views join the loss}
  asset:
    type: object
    additionalProperties: false
    default: {}
    description: 'Asset export (paper 3.5): generated from wildsmoke.asset.grids.AssetConfig'
    properties:
      grid_resolution: {type: integer, minimum: 4, maximum: 512, default: 64, description: grid cells along the longest axis of the
          asset's box}
  evaluate:
    type: object
    additionalProperties: false
    default: {}
    description: 'Evaluation: generated from wildsmoke.core.metrics.EvaluateConfig'
    properties:
      gt_alpha_threshold: {type: number, minimum: 0.0, maximum: 1.0, default: 0.03, description: ground-truth opacity above which a
          pixel counts as smoke}
      view_frame_stride: {type: integer, minimum: 1, default: 2, description: score the novel views of every n-th frame (rendering the
          ground truth costs)}
  prior:
    type: object
    additionalProperties: false
    default: {}
    description: 'View prior training data: generated from wildsmoke.views.prior_data.PriorDataConfig'
    properties:
      plumes: {type: integer, minimum: 1, default: 160, description: 'plumes simulated, each drawn at random'}
      frames: {type: integer, minimum: 3, default: 32, description: frames simulated a plume}
      samples_per_plume: {type: integer, minimum: 1, default: 4, description: 'frames rendered a plume, each at its own random camera
          and shading'}
      size: {type: integer, minimum: 16, maximum: 512, default: 128, description: 'side of the square renders [px]'}
      offsets:
        type: array
        items: {type: number, minimum: -180, maximum: 180}
        minItems: 1
        default: [-30.0, -20.0, -10.0, 10.0, 20.0, 30.0]
        description: azimuth offsets of the views to predict (the views stage's), each in [-180, 180] [deg]
      seed: {type: integer, minimum: 0, default: 0, description: seed of every draw}
  prior_model:
    type: object
    additionalProperties: false
    default: {}
    description: 'View prior: the network and its training: generated from wildsmoke.views.prior_model.PriorModelConfig'
    properties:
      width: {type: integer, minimum: 4, maximum: 64, default: 16, description: channels at full resolution; doubled at each coarser
          level}
      steps: {type: integer, minimum: 1, default: 4000, description: training steps (Adam)}
      batch: {type: integer, minimum: 1, default: 16, description: crops a step}
      crop: {type: integer, minimum: 8, default: 64, description: 'side of the square training crops [px]'}
      learning_rate: {type: number, exclusiveMinimum: 0, default: 0.002, description: Adam's step size at the start; cosine decay to
          zero}
      held_out_plumes: {type: integer, minimum: 0, default: 16, description: 'the dataset''s last plumes, kept out of training to measure
          the prior on'}
      validate_every: {type: integer, minimum: 1, default: 500, description: steps between two scores on the held-out plumes}
      seed: {type: integer, minimum: 0, default: 0, description: seed of the initial weights and of the crops drawn}
$defs:
  path: {type: string, minLength: 1}
  pair:
    type: array
    items: {type: number}
    minItems: 2
    maxItems: 2
  synthetic:
    type: object
    additionalProperties: false
    required: [frames, size, seed, smoke]
    description: SceneSpec fields; defaults, units and ranges are documented there (wildsmoke/synthetic.py)
    properties:
      frames: {type: integer, minimum: 2}
      size: {type: integer, minimum: 16, maximum: 4096, description: px, square frames: null}
      seed: {type: integer, minimum: 0}
      fps: {type: number, exclusiveMinimum: 0}
      smoke:
        enum: [light, dense]
      density_scale: {type: number, exclusiveMinimum: 0}
      buoyancy: {type: number, minimum: 0}
      plumes:
        enum: [1, 2]
      source_radius: {type: number, exclusiveMinimum: 0, description: cells}
      source_start: {type: integer, description: 'frame the source starts at (negative: before the clip)'}
      reference_frame: {type: integer, minimum: 0, description: 'frame whose opacity gives the reference mask (smoke absent at first:
          a later one)'}
      source_stop:
        type: [integer, 'null']
        description: 'frame the source stops at (null: never)'
      wind: {type: number, minimum: 0, description: side force, cells / frame^2: null}
      wind_angle_deg: {type: number}
      wind_turn_deg: {type: number}
      background:
        enum: [photo, bright, sky, wall, grey, moving]
      camera:
        enum: [orbit, rising, handheld, static, dolly]
      azimuth_deg: {$ref: '#/$defs/pair'}
      pitch_deg: {$ref: '#/$defs/pair'}
      radius: {$ref: '#/$defs/pair', description: world units, camera to the look-at point: null}
      target_height: {type: number}
      shake_deg: {type: number, minimum: 0}
      shake_units: {type: number, minimum: 0}
      focal: {type: number, exclusiveMinimum: 0, description: focal length / width (default 1.25)}
      preset: {$ref: '#/$defs/preset'}
      settings: {$ref: '#/$defs/scene_settings'}
  preset:
    enum: [fast, default, best]
    description: 'a bundle of stage settings chosen on the accuracy-time trade-off (wildsmoke/presets.py); default: the stage sections
      as they are'
  scene_settings:
    type: object
    additionalProperties: false
    description: 'this scene''s own stage settings, {stage: {key: value}}, over its preset and the stage sections'
    properties:
      ingest: {$ref: '#/properties/ingest'}
      annotate: {$ref: '#/properties/annotate'}
      geometry: {$ref: '#/properties/geometry'}
      masks: {$ref: '#/properties/masks'}
      cameras: {$ref: '#/properties/cameras'}
      views: {$ref: '#/properties/views'}
      dehaze: {$ref: '#/properties/dehaze'}
      extract: {$ref: '#/properties/extract'}
      physical: {$ref: '#/properties/physical'}
      visual: {$ref: '#/properties/visual'}
      asset: {$ref: '#/properties/asset'}
      evaluate: {$ref: '#/properties/evaluate'}
  vector3:
    type: array
    items: {type: number}
    minItems: 3
    maxItems: 3
  scenario:
    type: object
    additionalProperties: false
    properties:
      steps: {type: integer, minimum: 1, default: 100, description: solver steps}
      dt: {type: number, exclusiveMinimum: 0, default: 1.0, description: video frames per step}
      frame: {type: integer, minimum: 0, description: 'asset frame to start from (default: the last training frame)'}
      padding: {type: integer, minimum: 0, maximum: 256, default: 8, description: cells of clean air added on every side of the asset
          grid}
      effects:
        type: object
        additionalProperties: false
        default: {}
        description: only the effects listed here are simulated
        properties:
          buoyancy:
            description: asset (the learned value) or an upward acceleration in cells / frame^2 at the initial peak density
            oneOf:
            - {const: asset}
            - {type: number}
          wind: {$ref: '#/$defs/vector3', description: 'global constant acceleration, cells / frame^2 (the paper: [0.005, 0, 0])'}
          local_wind:
            type: object
            additionalProperties: false
            required: [force]
            properties:
              force: {$ref: '#/$defs/vector3', description: cells / frame^2}
              radius: {type: number, exclusiveMinimum: 0, default: 30, description: cells}
              centre: {$ref: '#/$defs/vector3', description: 'cells from the simulation grid''s corner (default: its centre)'}
          obstacle:
            type: object
            additionalProperties: false
            required: [centre]
            properties:
              centre: {$ref: '#/$defs/vector3', description: cells from the simulation grid's corner}
              radius: {type: number, exclusiveMinimum: 0, default: 10, description: cells}
      solver:
        type: object
        additionalProperties: false
        default: {}
        properties:
          boundary:
            enum: [open, closed]
            default: open
            description: all six sides of the simulation grid
          advection:
            enum: [maccormack, semi_lagrangian]
            default: maccormack
            description: density advection
          velocity_advection:
            enum: [maccormack, semi_lagrangian]
            default: maccormack
          limiter:
            enum: [revert, clamp]
            default: revert
            description: 'MacCormack limiter: revert = semi-Lagrangian fallback, clamp = PhiFlow''s'
          cg_rel_tol: {type: number, exclusiveMinimum: 0, default: 1.0e-05, description: 'pressure CG stops at |r| <= max(rel |b|, abs)'}
          cg_abs_tol: {type: number, minimum: 0, default: 1.0e-07}
          cg_max_iterations: {type: integer, minimum: 1, default: 1000}
          preconditioner:
            enum: [multigrid, jacobi]
            default: multigrid
            description: 'CG''s preconditioner: a multigrid V-cycle or the diagonal'
          max_cfl: {type: number, exclusiveMinimum: 0, default: 1.0, description: steps whose CFL number exceeds this are split into
              substeps}
          conserve_mass: {type: boolean, default: true, description: scale the advected density to the mass before the step less the
              outflow through open sides}
  scene:
    type: object
    additionalProperties: false
    required: [video, smoke, frames]
    oneOf:
    - required: [reference_mask]
      not:
        required: [box]
    - required: [box]
      not:
        required: [reference_mask]
    properties:
      video: {$ref: '#/$defs/path', description: mp4/avi/mov file or a folder of png/jpg frames}
      reference_mask: {$ref: '#/$defs/path', description: 'png of the reference frame, nonzero = smoke'}
      reference_frame: {type: integer, minimum: 0, description: 'frame (from 0) that reference_mask or box annotates, below frames.total;
          default 0'}
      box:
        description: '[x0, y0, x1, y1] around the smoke in the reference frame, source pixels (the SAM click)'
        type: array
        items: {type: number, minimum: 0}
        minItems: 4
        maxItems: 4
      smoke:
        enum: [light, dense, auto]
        description: smoke type; auto decides from background visibility
      frames:
        type: object
        additionalProperties: false
        required: [total, train]
        properties:
          total: {type: integer, minimum: 2, description: frames kept from the clip's start}
          train: {type: integer, minimum: 1, description: training frames; the rest are future frames (round(0.89 * total))}
      dust3r: {$ref: '#/$defs/path', description: dust3r.npz (DESIGN.md)}
      transforms: {$ref: '#/$defs/path', description: 'NeRF-style JSON of calibrated cameras (transform_matrix, camera_angle_x), the
          entry whose file_name is the video''s'}
      masks: {$ref: '#/$defs/path', description: folder of png masks to import, one a frame in name order: null}
      views: {$ref: '#/$defs/path', description: folder of SV4D 2.0 mp4 outputs to import}
      gt: {$ref: '#/$defs/path', description: gt.npz ground truth (synthetic scenes)}
      preset: {$ref: '#/$defs/preset'}
      settings: {$ref: '#/$defs/scene_settings'}
      simulate:
        type: object
        description: 'simulation scenarios, by name: results/{scene}/sim/{name}.h5 (wildsmoke/simulation.py for the units)'
        propertyNames:
          pattern: ^[A-Za-z][A-Za-z0-9_-]*$
          not:
            enum: [reconstruction, asset]
          description: reconstruction is the asset's VDB sequence, asset the export rule's own input
        additionalProperties: {$ref: '#/$defs/scenario'}
