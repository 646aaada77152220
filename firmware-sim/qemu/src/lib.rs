//! The emulated board: QEMU's mps2-an386 (Cortex-M4F) with its CMSDK APB UART0 as the link to
//! the host and SysTick as the clock. The firmware itself is rlfc-core's, unchanged: a binary
//! builds a [`rlfc_core::firmware::Firmware`] and hands it to [`run`].
//!
//! - Clock: SysTick on the 25 MHz processor clock, extended to 64 bits by counting its wraps
//!   in the SysTick exception. Under `qemu-system-arm -icount shift=N` every instruction
//!   advances virtual time by 2^N ns, so a tick of this clock is `40 / 2^N` instructions.
//! - Serial: UART0 at `0x4000_4000`, polled.
//! - Stack: painted with a pattern at boot; the lowest overwritten word gives the peak use.
#![no_std]

use core::cell::Cell;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::exception;
use rlfc_core::control::{Clock, Serial};
use rlfc_core::firmware::{Board, Firmware};
use rlfc_core::link::MAX_FRAME;
use rlfc_core::policy::{Policy, PolicyError};

/// Processor clock of the mps2-an386 (and SysTick's, with the processor as its source).
pub const CPU_HZ: u32 = 25_000_000;

const UART0: usize = 0x4000_4000;
const UART_DATA: *mut u32 = UART0 as *mut u32;
const UART_STATE: *mut u32 = (UART0 + 0x04) as *mut u32;
const UART_CTRL: *mut u32 = (UART0 + 0x08) as *mut u32;
const UART_BAUDDIV: *mut u32 = (UART0 + 0x10) as *mut u32;
const STATE_TX_FULL: u32 = 1;
const STATE_RX_FULL: u32 = 2;

const STACK_PAINT: u32 = 0xA5C3_5A3C;
const SYST_RELOAD: u32 = 0x00FF_FFFF;

static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

unsafe extern "C" {
    /// End of the statics (cortex-m-rt's link.x): the lowest address the stack may reach.
    static mut __sheap: u32;
    /// Top of RAM, where the stack starts.
    static _stack_start: u32;
}

/// The board: clock, UART0 and stack measurement.
pub struct Qemu {
    last: Cell<u64>,
}

impl Qemu {
    /// Starts SysTick, enables UART0 and paints the free stack.
    pub fn take() -> Self {
        let mut p = match cortex_m::Peripherals::take() {
            Some(p) => p,
            None => panic!("peripherals taken twice"),
        };
        paint_stack();
        // SAFETY: UART0's registers exist on mps2-an386 at these addresses; this is their only
        // user. QEMU wants BAUDDIV >= 16; CTRL bit 0 enables TX, bit 1 RX.
        unsafe {
            UART_BAUDDIV.write_volatile(16);
            UART_CTRL.write_volatile(0b11);
        }
        p.SYST.set_clock_source(SystClkSource::Core);
        p.SYST.set_reload(SYST_RELOAD);
        p.SYST.clear_current();
        p.SYST.enable_interrupt();
        p.SYST.enable_counter();
        Self { last: Cell::new(0) }
    }
}

/// Fills the unused stack, from the end of the statics to a little below the current stack
/// pointer, with [`STACK_PAINT`].
#[inline(always)]
fn paint_stack() {
    let sp = cortex_m::register::msp::read() as usize;
    let bottom = &raw mut __sheap as usize;
    let top = sp.saturating_sub(64) & !3;
    let mut at = bottom;
    while at < top {
        // SAFETY: [bottom, top) is RAM between the statics and the live stack: nothing uses
        // it yet.
        unsafe { (at as *mut u32).write_volatile(STACK_PAINT) };
        at += 4;
    }
}

/// The actor of the policy in flash: every check of the file, CRC included, then `new` (the
/// typed actor's constructor, which checks the compiled sizes). A damaged policy or one of
/// other sizes stops the firmware with a panic that says which.
pub fn boot_actor<A>(
    bytes: &'static [u8],
    new: impl FnOnce(&Policy<'static>) -> Result<A, PolicyError>,
) -> A {
    let policy = match Policy::decode(bytes) {
        Ok(p) => p,
        Err(_) => panic!("the policy in flash is damaged"),
    };
    match new(&policy) {
        Ok(a) => a,
        Err(_) => panic!("the policy does not match the compiled sizes"),
    }
}

/// Peak stack use since boot, bytes: from the top of RAM down to the lowest overwritten word.
pub fn stack_peak() -> u32 {
    let bottom = &raw mut __sheap as usize;
    let top = &raw const _stack_start as usize;
    let mut at = bottom;
    // SAFETY: reads of RAM between the statics and the stack's top, word aligned.
    while at < top && unsafe { (at as *const u32).read_volatile() } == STACK_PAINT {
        at += 4;
    }
    (top - at) as u32
}

impl Clock for Qemu {
    fn hz(&self) -> u32 {
        CPU_HZ
    }

    fn now(&self) -> u64 {
        let t = loop {
            let wraps = WRAPS.load(Ordering::Acquire);
            let value = SYST::get_current();
            if WRAPS.load(Ordering::Acquire) == wraps {
                break (u64::from(wraps) << 24) | u64::from(SYST_RELOAD - value);
            }
        };
        // A wrap whose exception is still pending reads as a jump back by one period.
        let t = if t < self.last.get() {
            t + (1 << 24)
        } else {
            t
        };
        self.last.set(t);
        t
    }
}

impl Serial for Qemu {
    fn read_byte(&mut self) -> Option<u8> {
        // SAFETY: UART0 registers, see `take`.
        unsafe {
            if UART_STATE.read_volatile() & STATE_RX_FULL != 0 {
                Some(UART_DATA.read_volatile() as u8)
            } else {
                None
            }
        }
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            // SAFETY: UART0 registers, see `take`.
            unsafe {
                while UART_STATE.read_volatile() & STATE_TX_FULL != 0 {}
                UART_DATA.write_volatile(u32::from(b));
            }
        }
    }
}

impl Board for Qemu {
    fn stack_peak_bytes(&self) -> u32 {
        stack_peak()
    }
}

/// Feeds every byte UART0 receives to `firmware`, forever: gathered up to a frame delimiter (or
/// a pause in the stream, or a whole frame's length), so that a frame that arrives without a
/// pause reaches the firmware in one slice and is decoded in bulk.
pub fn run<F: Firmware>(mut firmware: F) -> ! {
    let mut board = Qemu::take();
    let mut chunk = [0u8; MAX_FRAME];
    loop {
        let mut n = 0;
        while let Some(slot) = chunk.get_mut(n) {
            match board.read_byte() {
                Some(byte) => {
                    *slot = byte;
                    n += 1;
                    if byte == 0 {
                        break;
                    }
                }
                None if n > 0 => break,
                None => {}
            }
        }
        firmware.on_bytes(&chunk[..n], &mut board);
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    cortex_m_semihosting::hprintln!("firmware panic: {}", info);
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {}
}
