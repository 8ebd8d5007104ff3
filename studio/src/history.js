// Undo and redo: snapshots of the document (JSON text), at most `limit` kept.
export function createHistory(limit = 200) {
  let past = [];
  let future = [];
  return {
    push(doc) {
      past.push(JSON.stringify(doc));
      if (past.length > limit) past.shift();
      future = [];
    },
    undo(current) {
      if (!past.length) return null;
      future.push(JSON.stringify(current));
      return JSON.parse(past.pop());
    },
    redo(current) {
      if (!future.length) return null;
      past.push(JSON.stringify(current));
      return JSON.parse(future.pop());
    },
    get canUndo() { return past.length > 0; },
    get canRedo() { return future.length > 0; },
    clear() { past = []; future = []; },
  };
}
