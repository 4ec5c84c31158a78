// Decoding the page's embedded data: graspmap writes every large array as base64 of its
// little-endian bytes ({dtype, b64}), 4/3 the raw size instead of about 3x as JSON text.
const kTypes = { f32: Float32Array, u32: Uint32Array, i32: Int32Array, u16: Uint16Array };

export function decodeArray(a) {
  if (a === null || a === undefined) return null;
  const Type = kTypes[a.dtype];
  if (!Type) throw new Error(`embedded array has dtype ${a.dtype}; expected one of ${Object.keys(kTypes).join(', ')}`);
  const text = atob(a.b64);
  const bytes = new Uint8Array(text.length);
  for (let i = 0; i < text.length; ++i) bytes[i] = text.charCodeAt(i);
  if (bytes.length % Type.BYTES_PER_ELEMENT !== 0) throw new Error(`embedded ${a.dtype} array has ${bytes.length} bytes`);
  return new Type(bytes.buffer);
}

// Decodes every {dtype, b64} object in place, recursively.
export function decodeTree(node) {
  if (Array.isArray(node)) return node.map(decodeTree);
  if (node && typeof node === 'object') {
    if (typeof node.dtype === 'string' && typeof node.b64 === 'string') return decodeArray(node);
    for (const k of Object.keys(node)) node[k] = decodeTree(node[k]);
  }
  return node;
}
