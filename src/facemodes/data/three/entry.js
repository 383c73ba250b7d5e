// What the avatar viewer page (facemodes.report.viewer) takes from three.js: esbuild bundles these, and only what they
// use, into three.bundle.min.js (README.md says how).
export {
  AnimationMixer, Box3, Color, DirectionalLight, HemisphereLight, LoopOnce, PerspectiveCamera, REVISION, Scene,
  Vector3, WebGLRenderer,
} from "three";
export { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
export { OrbitControls } from "three/addons/controls/OrbitControls.js";
