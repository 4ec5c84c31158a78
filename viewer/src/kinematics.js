// Forward kinematics of the hand the map was built with, for drawing it at a pose's
// q_goal. It mirrors graspmap::hands::ForwardKinematics (hands/src/kinematics.cpp):
// every joint's value is coeff * q[dof] + offset (mimic joints resolved), a link's pose is
// parent * X_PJ * motion(axis, value), and poses are re-expressed in the palm frame P.
// tests/viewer checks that the fingertip centres it gives lie on p - r n of the stored
// contacts.
import * as THREE from 'three';

// 12 numbers, row-major 3x4 [R | t] -> Matrix4.
export function matrixFromRows(a) {
  const m = new THREE.Matrix4();
  m.set(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], 0, 0, 0, 1);
  return m;
}

export function prepareHand(hand) {
  for (const j of hand.joints) {
    j.X = matrixFromRows(j.X_PJ);
    j.axisVec = new THREE.Vector3(...j.axis);
  }
  for (const link of hand.links) for (const s of link.shapes) s.X = matrixFromRows(s.X_LG);
  return hand;
}

// Link poses in the palm frame for independent joint values q (hand dof order).
export function linkPosesInPalm(hand, q) {
  const X = new Array(hand.links.length);
  const motion = new THREE.Matrix4();
  for (const l of hand.link_order) {
    const link = hand.links[l];
    if (link.parent_joint < 0) {
      X[l] = new THREE.Matrix4();
      continue;
    }
    const j = hand.joints[link.parent_joint];
    const value = j.dof >= 0 ? j.coeff * q[j.dof] + j.offset : 0;
    if (j.type === 'revolute' || j.type === 'continuous') motion.makeRotationAxis(j.axisVec, value);
    else if (j.type === 'prismatic') motion.makeTranslation(j.axisVec.x * value, j.axisVec.y * value, j.axisVec.z * value);
    else motion.identity();
    X[l] = X[j.parent_link].clone().multiply(j.X).multiply(motion);
  }
  const X_PR = X[hand.palm_link].clone().invert();
  return X.map((m) => X_PR.clone().multiply(m));
}
