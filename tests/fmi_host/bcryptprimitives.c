//! ProcessPrng, the one function of Windows' bcryptprimitives.dll that Rust's standard library
//! imports, for the Windows layer the tests run the win64 FMUs on, which lacks that library
//! (Windows 10 and later have it). It fills the buffer from the system's random number
//! generator, as the real one does; the FMUs use it only to seed hash tables.

#include <windows.h>
#include <bcrypt.h>

__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T len) {
    while (len > 0) {
        ULONG n = len > 0x40000000 ? 0x40000000 : (ULONG)len;
        if (BCryptGenRandom(NULL, data, n, BCRYPT_USE_SYSTEM_PREFERRED_RNG) != 0)
            return FALSE;
        data += n;
        len -= n;
    }
    return TRUE;
}
