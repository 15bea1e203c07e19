# Source this file (". scripts/env.sh") to get Radiance 6 (from the pyradiance
# wheel) on PATH and its library on RAYPATH, and candela's release binary ($CARGO_TARGET_DIR or target/, release/) on PATH.
# Exports RADIANCE_DIR (pyradiance's package folder, with bin/ and lib/).
_candela_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
RADIANCE_DIR=${CANDELA_RADIANCE_BIN:-$(python3 -c "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))" 2>/dev/null)}
if [ -n "$RADIANCE_DIR" ] && [ -x "$RADIANCE_DIR/bin/rtrace" ]; then
    export RADIANCE_DIR
    case ":$PATH:" in *":$RADIANCE_DIR/bin:"*) ;; *) PATH=$RADIANCE_DIR/bin:$PATH ;; esac
    export RAYPATH=.:$RADIANCE_DIR/lib
else
    echo "scripts/env.sh: pyradiance not found (run scripts/setup.sh); RAYPATH left as is" >&2
fi
_candela_bin=${CARGO_TARGET_DIR:-$_candela_root/target}/release
case ":$PATH:" in *":$_candela_bin:"*) ;; *) PATH=$_candela_bin:$PATH ;; esac
export PATH
unset _candela_root _candela_bin
